"""The IMU noise at rest on the real EuRoC V1_02 IMU, against its ground truth.

The recording begins with the MAV on the ground, rotors running (0.25-4.0 s): its IMU shows 4.66x the
datasheet densities there, and the stated (datasheet) noise is raised to that before any stage reads it
(:func:`visfm_gtsam.imu_noise.floor_at_rest`).  Tracks: stereo, synthesised from the ground truth through
the real calibration (0.5 px).  Measured here: ATE 0.0076 / 0.0111 m (final / online) with the noise at
rest, 0.0173 / 0.0243 m with the datasheet noise (``visfm vio tests/data/euroc_v102_imu_gt_40s --tracks
groundtruth``: 0.008 / 0.011 and 0.018 / 0.025 m, docs/consistency.md).  Bounds: at most 0.7x the
datasheet run's final and online ATE (measured 0.44x / 0.46x), and at most 0.015 m final (0.0076).
"""

import numpy as np
import pytest

from conftest import EUROC_V102
from visfm_gtsam.metrics import ate_rmse
from visfm_gtsam.recording import load_recording
from visfm_gtsam.vio.config import load_vio_config
from visfm_gtsam.vio.pipeline import run_vio


def _ate(rec, from_rest: bool) -> tuple[float, float, object]:
    cfg = load_vio_config(None, [f"imu.noise_from_rest={'true' if from_rest else 'false'}"]).resolved(
        rec.imu_noise, imu=rec.imu)
    run = run_vio(rec.imu, rec.rig, rec.frames, cfg, prior_offset=rec.time_offset)
    out = []
    for traj in (run.smoothed, run.online):
        ok = (traj.t >= rec.truth.t_start) & (traj.t <= rec.truth.t_end)
        out.append(ate_rmse(traj.p_w[ok], rec.truth.at(traj.t[ok]).p_w))
    return out[0], out[1], cfg.imu_noise


@pytest.fixture(scope="module")
def v102():
    return load_recording(EUROC_V102, tracks="groundtruth")


def test_noise_at_rest_makes_real_imu_vio_more_accurate(v102):
    final_on, online_on, noise_on = _ate(v102, True)
    final_off, online_off, noise_off = _ate(v102, False)
    assert noise_off.rest_scale == 1.0 and 4.0 < noise_on.rest_scale < 5.5
    assert noise_on.rest_span[0] < 0.5 and 3.5 < noise_on.rest_span[1] < 4.5
    assert np.isfinite([final_on, online_on, final_off, online_off]).all()
    assert final_on < 0.7 * final_off and online_on < 0.7 * online_off
    assert final_on < 0.015
