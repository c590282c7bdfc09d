"""Wrong matches for outlier experiments: corrupt a share of the tracks of a window.

Two kinds of wrong match, both applied to whole frames of a track (every
camera's observation of that track in the chosen frames):

* ``"random"``: the observation jumps to a uniformly random pixel of its image
  (a tracker that lost the feature and locked onto something else);
* ``"swap"``: two tracks exchange their observations in the chosen frames
  (a data-association error between two real features).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..types import Observations, Window

__all__ = ["corrupt_tracks", "CONTAMINATION_MODES"]

CONTAMINATION_MODES = ("random", "swap")


def corrupt_tracks(window: Window, fraction: float, rng: np.random.Generator, mode: str = "random",
                   frames: tuple[int, int] = (1, 2)) -> tuple[Window, np.ndarray]:
    """(window with wrong matches, (N,) bool mask of the corrupted observations).

    fraction: share of the tracks to corrupt; frames: (min, max) number of a
    track's frames that go wrong (clipped to the frames it has).  Observation
    order, times and cameras are kept; only xy (``"random"``) or point ids
    (``"swap"``) change.
    """
    if mode not in CONTAMINATION_MODES:
        raise InputError("mode", f"one of {CONTAMINATION_MODES}", repr(mode))
    if not 0.0 <= fraction <= 1.0:
        raise InputError("fraction", "a share in [0, 1]", repr(fraction))
    obs = window.obs
    xy = obs.xy.copy()
    pid = obs.point_id.copy()
    ids = np.unique(obs.point_id)
    n_bad = int(round(fraction * ids.size))
    if mode == "swap":
        n_bad -= n_bad % 2
    bad = rng.choice(ids, size=n_bad, replace=False)
    hit = np.zeros(len(obs), dtype=bool)

    def pick_frames(m):
        fr = np.unique(obs.frame_t[m])
        k = int(rng.integers(frames[0], frames[1] + 1))
        return rng.choice(fr, size=min(k, fr.size), replace=False)

    if mode == "random":
        for b in bad:
            m = obs.point_id == b
            mm = m & np.isin(obs.frame_t, pick_frames(m))
            for c in np.unique(obs.cam[mm]):
                cam = window.rig[int(c)]
                sel = mm & (obs.cam == c)
                if cam.K is None:
                    xy[sel] = rng.uniform(-0.6, 0.6, (int(sel.sum()), 2))
                    continue
                w = cam.width or int(2 * cam.K[0, 2] + 1)
                h = cam.height or int(2 * cam.K[1, 2] + 1)
                uv = rng.uniform([0.0, 0.0], [w - 1.0, h - 1.0], (int(sel.sum()), 2))
                xy[sel] = (uv - cam.K[:2, 2]) / np.diag(cam.K)[:2]
            hit |= mm
    else:
        for a, b in zip(bad[0::2], bad[1::2]):
            ma, mb = obs.point_id == a, obs.point_id == b
            common = np.intersect1d(np.unique(obs.frame_t[ma]), np.unique(obs.frame_t[mb]))
            if common.size == 0:
                continue
            k = int(rng.integers(frames[0], frames[1] + 1))
            sel = rng.choice(common, size=min(k, common.size), replace=False)
            sa = ma & np.isin(obs.frame_t, sel)
            sb = mb & np.isin(obs.frame_t, sel)
            pid[sa], pid[sb] = b, a
            hit |= sa | sb
    out = Observations(obs.t, obs.cam, pid, xy, obs.frame_t)
    return window.with_obs(out), hit
