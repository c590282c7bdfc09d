"""`visfm init` on the embedded real data: cheirality recovery and window growth.

Measured values (this code, the embedded EuRoC V1_01 file) are written beside the assertions.
"""

import numpy as np
import pytest

from visfm_gtsam.cli.init import init_at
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
    r = init_at(None, 18.0, recording=rec)  # measured: 3.0 s window, tilt std 0.146 deg
    assert r["status"] == "ok"
    assert r["attempts"][-1]["frames"] == r["frames"]
    assert all(a["tilt_std_deg"] is None or a["tilt_std_deg"] > 0.15 for a in r["attempts"][:-1])


def test_no_grow_keeps_the_single_window(rec):
    r = init_at(None, 18.0, recording=rec, grow=())
    assert len(r["attempts"]) == 1 and r["frames"] == 15 and r["window_s"] == pytest.approx(2.1, abs=0.06)


def test_the_json_says_where_the_tracks_came_from(rec):
    assert init_at(None, 18.0, recording=rec, grow=())["tracks"] == "file"
