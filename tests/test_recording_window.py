"""``Recording.window(t0, frames, stride)`` against its contract (README "Using it from Python").

The window starts at the first frame at or after t0, holds exactly ``frames`` frames taken every
``stride``-th frame of the recording, its observations are exactly those frames' observations (tracks
seen once dropped), its t0 is the first frame's time, and a window that cannot fit is an InputError
naming the argument.  Checked on the embedded EuRoC V1_01 recording and on a small synthetic one
with irregular frame times, both against an independent reading of the frame list.
"""

from pathlib import Path

import numpy as np
import pytest

from visfm_gtsam import InputError
from visfm_gtsam.recording import Recording, load_recording
from visfm_gtsam.sim import make_rig
from visfm_gtsam.types import Frame, ImuData


@pytest.fixture(scope="module")
def rec():
    return load_recording()


def _synthetic_recording() -> Recording:
    """11 frames at irregular times over a static IMU; frame k sees points k .. k+3 in camera 0 at
    distinct coordinates, so every frame keeps tracks shared with its neighbours at strides 1 and 2."""
    t_frames = np.array([0.10, 0.13, 0.21, 0.26, 0.34, 0.40, 0.47, 0.52, 0.61, 0.66, 0.74])
    rng = np.random.default_rng(7)
    frames = []
    for k, t in enumerate(t_frames):
        pid = np.arange(k, k + 4)
        frames.append(Frame(float(t), np.zeros(4, int), pid, rng.uniform(-0.4, 0.4, (4, 2))))
    t_imu = np.arange(0.0, 0.8001, 0.005)
    acc = np.tile([0.0, 0.0, 9.81], (t_imu.size, 1))
    imu = ImuData(t_imu, np.zeros((t_imu.size, 3)), acc)
    return Recording(name="synthetic", imu=imu, rig=make_rig(stereo=False), frames=frames, t0_abs=0.0,
                     truth=None, source="eqvio", path=Path("synthetic"))


@pytest.fixture(scope="module")
def synth():
    return _synthetic_recording()


def _first_at_or_after(rec: Recording, t0: float) -> int:
    return next(i for i, f in enumerate(rec.frames) if f.t >= t0)


def _rows(frame_t, cam, pid, xy, t):
    """Observations as a sorted list of hashable rows (frame time, camera, point, x, y, time)."""
    return sorted(zip(np.asarray(frame_t).tolist(), np.asarray(cam).tolist(), np.asarray(pid).tolist(),
                      np.asarray(xy)[:, 0].tolist(), np.asarray(xy)[:, 1].tolist(), np.asarray(t).tolist()))


def _check_contract(rec: Recording, t0: float, frames: int, stride: int):
    """The window against the frame list; returns it."""
    w = rec.window(t0, frames=frames, stride=stride)
    i0 = _first_at_or_after(rec, t0)
    picked = [rec.frames[i0 + j * stride] for j in range(frames)]
    # exactly `frames` frames, `stride` apart in the recording's frame list, from the first at or after t0
    np.testing.assert_array_equal(w.frame_times, [f.t for f in picked])
    assert w.n_frames == frames
    assert w.t0 == picked[0].t
    # the observations are exactly those frames' observations, tracks seen once dropped
    ft = np.concatenate([np.full(len(f), f.t) for f in picked])
    cam = np.concatenate([f.cam for f in picked])
    pid = np.concatenate([f.point_id for f in picked])
    xy = np.concatenate([f.xy for f in picked])
    t_obs = np.concatenate([f.t_obs for f in picked])
    ids, counts = np.unique(pid, return_counts=True)
    keep = np.isin(pid, ids[counts >= 2])
    assert _rows(w.obs.frame_t, w.obs.cam, w.obs.point_id, w.obs.xy, w.obs.t) == \
        _rows(ft[keep], cam[keep], pid[keep], xy[keep], t_obs[keep])
    return w


@pytest.mark.parametrize("t0, frames, stride", [
    (12.0, 15, 3),     # the README example: 12.0 s .. 14.1 s
    (11.99, 15, 3),    # between frames: the next one (12.0 s)
    (12.01, 15, 3),    # just after a frame: the next one (12.05 s)
    (0.0, 7, 1),       # the first frame
    (3.3, 5, 7),       # a wide stride
])
def test_embedded_window_follows_the_frame_list(rec, t0, frames, stride):
    _check_contract(rec, t0, frames, stride)


def test_readme_example_window(rec):
    w = rec.window(t0=12.0, frames=15, stride=3)
    assert w.n_frames == 15 and w.t0 == pytest.approx(12.0, abs=1e-6)
    assert w.frame_times[-1] == pytest.approx(14.1, abs=1e-6)   # (15 - 1) x 3 frames at 20 Hz = 2.1 s
    np.testing.assert_allclose(np.diff(w.frame_times), 0.15, atol=1e-6)


@pytest.mark.parametrize("t0", [0.0, 0.10, 0.11, 0.13, 0.2100001, 0.26])
@pytest.mark.parametrize("frames, stride", [(3, 1), (4, 2), (3, 3), (6, 1)])
def test_synthetic_window_follows_the_frame_list(synth, t0, frames, stride):
    assert _first_at_or_after(synth, t0) + (frames - 1) * stride < len(synth.frames)
    _check_contract(synth, t0, frames, stride)


def test_last_start_fits_and_the_next_does_not(synth, rec):
    for r, frames, stride in ((synth, 4, 2), (synth, 3, 1), (rec, 15, 3)):
        span = (frames - 1) * stride
        last = len(r.frames) - 1 - span
        w = _check_contract(r, r.frames[last].t, frames, stride)
        assert w.frame_times[-1] == r.frames[-1].t   # the window ends on the recording's last frame
        with pytest.raises(InputError) as e:
            r.window(r.frames[last + 1].t, frames=frames, stride=stride)
        assert e.value.field == "t0"


def test_window_longer_than_the_data_names_frames(synth):
    n = len(synth.frames)
    _check_contract(synth, 0.0, n, 1)                      # every frame fits
    with pytest.raises(InputError) as e:
        synth.window(0.0, frames=n + 1, stride=1)
    assert e.value.field == "frames"
    with pytest.raises(InputError) as e:
        synth.window(0.0, frames=(n - 1) // 2 + 2, stride=2)
    assert e.value.field == "frames"


@pytest.mark.parametrize("kwargs, field", [
    (dict(t0=0.75), "t0"),                       # after the last frame
    (dict(t0=float("nan")), "t0"),
    (dict(t0=0.1, frames=2), "frames"),
    (dict(t0=0.1, frames=3.0), "frames"),
    (dict(t0=0.1, stride=0), "stride"),
])
def test_caller_mistakes_name_the_argument(synth, kwargs, field):
    args = dict(frames=3, stride=1) | kwargs
    with pytest.raises(InputError) as e:
        synth.window(**args)
    assert e.value.field == field


def test_window_without_tracks_is_an_input_error(synth):
    frames = [Frame(f.t, f.cam[:0], f.point_id[:0], f.xy[:0]) for f in synth.frames]
    empty = Recording(name="empty", imu=synth.imu, rig=synth.rig, frames=frames, t0_abs=0.0, truth=None,
                      source="eqvio", path=Path("empty"))
    with pytest.raises(InputError) as e:
        empty.window(0.1, frames=3, stride=1)
    assert e.value.field == "t0"
