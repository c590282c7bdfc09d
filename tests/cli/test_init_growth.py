"""`visfm init` on the embedded real data: cheirality recovery and window growth.

Measured values (this code, the embedded EuRoC V1_01 file) are written beside the assertions.
"""

import numpy as np
import pytest

from visfm_gtsam.cli.init import InitDefaults, init_at
from visfm_gtsam.recording import load_recording


@pytest.fixture(scope="module")
def rec():
    return load_recording()


def test_cheirality_recovery_drops_tracks(rec):
    # T = 13 s: 9 short, low-parallax tracks come out behind the camera; dropped, the window passes
    r = init_at(None, 13.0, recording=rec, grow=())
    assert r["status"] == "ok" and r["n_dropped_tracks"] > 0 and r["frames"] == 15


def test_growth_accepts_the_takeoff_window(rec):
    # T = 6 s (take-off): the 2.1 s window is refused (cheirality: a wrong gyroscope bias, not a few
    # tracks); the 6 s window is accepted with tilt std 0.19 deg (measured, noise estimated per window)
    assert init_at(None, 6.0, recording=rec, grow=())["status"] == "cheirality"
    r = init_at(None, 6.0, recording=rec)
    assert r["status"] == "ok" and r["window_s"] > 2.5 and r["attempts"][0]["status"] == "cheirality"
    assert r["tilt_std_deg"] is not None and r["tilt_std_deg"] < 0.48  # measured 0.19
    assert np.linalg.norm(r["g0_imu"]) == pytest.approx(9.81)


def test_growth_stops_at_the_first_confident_window(rec):
    r = init_at(None, 18.0, recording=rec)  # measured: 2.1 s window 0.349 deg, 3.0 s window 0.146 deg
    limit = InitDefaults.max_tilt_std_deg
    assert r["status"] == "ok"
    assert r["attempts"][-1]["frames"] == r["frames"]
    assert all(a["tilt_std_deg"] is None or a["tilt_std_deg"] > limit for a in r["attempts"][:-1])
    # the search stopped because this window is under the limit (or it is the largest one), and it is not
    # the first window: the 2.1 s window is above the limit here (measured 0.349 deg, 2.3x the limit)
    last = r["attempts"][-1]
    assert last["status"] == "ok" and (last["tilt_std_deg"] <= limit or r["frames"] == max(InitDefaults.grow))
    assert len(r["attempts"]) >= 2 and r["attempts"][0]["tilt_std_deg"] > limit
    assert r["tilt_std_deg"] == last["tilt_std_deg"]


@pytest.fixture(scope="module")
def single_18s(rec):
    return init_at(None, 18.0, recording=rec, grow=())


def test_no_grow_keeps_the_single_window(single_18s):
    r = single_18s
    assert len(r["attempts"]) == 1 and r["frames"] == 15 and r["window_s"] == pytest.approx(2.1, abs=0.06)


def test_the_json_says_where_the_tracks_came_from(single_18s):
    assert single_18s["tracks"] == "file"



def _attempts(r):
    return [(a["frames"], a["status"], a["tilt_std_deg"]) for a in r["attempts"]]


def _expected(attempts, limit):
    """The accept rule on recorded windows: grow while a window is refused or its tilt std exceeds the limit,
    stop at the first accepted one under it; none: the accepted one with the smallest tilt std, else the
    first.  Returns (number of attempts made, index of the window returned)."""
    for i, (_, status, tilt) in enumerate(attempts):
        if status == "ok" and tilt <= limit:
            return i + 1, i
    ok = [i for i, a in enumerate(attempts) if a[1] == "ok"]
    return len(attempts), (min(ok, key=lambda i: attempts[i][2]) if ok else 0)


@pytest.fixture(scope="module")
def every_window_at_6s(rec):
    """T = 6 s (take-off, the 2.1 s window refused): with a limit no window meets, the growth runs through
    every size and records each window's status and tilt std (measured: refused, 0.458, 0.205, 0.192 deg
    for 2.1, 3.0, 4.05, 6.0 s, each window's noise levels estimated)."""
    r = init_at(None, 6.0, recording=rec, max_tilt_std_deg=1e-9)
    assert [a[0] for a in _attempts(r)] == [InitDefaults.frames, *sorted(InitDefaults.grow)]
    return r


def test_no_window_under_the_limit_returns_the_smallest_tilt(every_window_at_6s):
    full = _attempts(every_window_at_6s)
    n, k = _expected(full, 1e-9)
    assert n == len(full) and full[0][1] != "ok" and all(a[1] == "ok" for a in full[1:])
    assert every_window_at_6s["frames"] == full[k][0]
    assert every_window_at_6s["tilt_std_deg"] == min(a[2] for a in full[1:])


def test_growth_stops_where_the_accept_rule_says(rec, every_window_at_6s):
    """A limit between the recorded windows' tilt stds (their geometric mean: no window sits near it): past
    the refused window and the one above the limit, the growth stops at the first accepted window under
    it, and returns it."""
    full = _attempts(every_window_at_6s)
    tilts = sorted(a[2] for a in full if a[1] == "ok")
    assert tilts[-1] > 1.5 * tilts[-2]   # the limit between them is well separated from both (measured 2.2x)
    for limit, n_expected in ((float(np.sqrt(tilts[-1] * tilts[-2])), 3),):
        n, k = _expected(full, limit)
        assert n == n_expected
        r = init_at(None, 6.0, recording=rec, max_tilt_std_deg=limit)
        got = _attempts(r)
        assert [a[:2] for a in got] == [a[:2] for a in full[:n]], (limit, got, full)
        for a, b in zip(got, full):
            assert (a[2] is None) == (b[2] is None) and (a[2] is None or a[2] == pytest.approx(b[2], rel=1e-6))
        assert r["status"] == "ok" and r["frames"] == full[k][0] and r["tilt_std_deg"] <= limit
        assert all(a[1] != "ok" or a[2] > limit for a in got[:-1])


def test_a_first_window_under_the_limit_is_kept(rec, single_18s):
    """T = 18 s: a limit above the 2.1 s window's own tilt std stops the growth at that window."""
    tilt = single_18s["tilt_std_deg"]
    assert single_18s["status"] == "ok" and tilt is not None   # measured 0.349 deg
    r = init_at(None, 18.0, recording=rec, max_tilt_std_deg=1.5 * tilt)
    assert _attempts(r) == [(InitDefaults.frames, "ok", pytest.approx(tilt, rel=1e-6))]
    assert r["frames"] == InitDefaults.frames and r["tilt_std_deg"] == pytest.approx(tilt, rel=1e-6)
