"""write_eqvio -> read_eqvio round trips (the track CSV of ``visfm track``) and the format's extensions."""

import numpy as np
import pytest

from visfm_gtsam.errors import DataFormatError, InputError
from visfm_gtsam.io.eqvio import read_eqvio, write_eqvio
from visfm_gtsam.sim import make_rig
from visfm_gtsam.sim.stream import simulate_stream
from visfm_gtsam.types import frames_from_observations


def test_round_trip_of_the_embedded_file_is_exact(tmp_path):
    d = read_eqvio()
    p = write_eqvio(tmp_path / "t.csv", imu=d.imu, rig=d.rig, frames=frames_from_observations(d.obs),
                    t0_abs=d.t0_abs)
    e = read_eqvio(p)
    assert np.array_equal(e.obs.xy, d.obs.xy) and np.array_equal(e.obs.point_id, d.obs.point_id)
    assert np.array_equal(e.obs.t, d.obs.t) and np.array_equal(e.imu.acc, d.imu.acc)
    assert np.array_equal(e.imu.gyro, d.imu.gyro) and e.t0_abs == d.t0_abs
    assert np.abs(e.rig[0].T_imu_cam - d.rig[0].T_imu_cam).max() < 1e-15
    assert np.array_equal(e.rig[0].K, d.rig[0].K)


def test_stereo_rolling_shutter_round_trip(tmp_path):
    s = simulate_stream(np.random.default_rng(0), duration=1.5, rig=make_rig(stereo=True, row_time=3e-5))
    p = write_eqvio(tmp_path / "s.csv.gz", imu=s.imu, rig=s.rig, frames=s.frames, t0_abs=12.5)
    e = read_eqvio(p)
    assert len(e.rig) == 2 and e.t0_abs == 12.5
    for a, b in zip(e.rig.cameras, s.rig.cameras):
        assert np.abs(a.T_imu_cam - b.T_imu_cam).max() < 1e-15 and a.row_time == b.row_time
        assert (a.width, a.height) == (b.width, b.height)
    obs = np.concatenate([f.t_obs for f in s.frames])
    cams = np.concatenate([f.cam for f in s.frames])
    assert np.array_equal(e.obs.t, obs) and np.array_equal(e.obs.cam, cams)
    assert np.any(e.obs.t > e.obs.frame_t)  # rolling shutter: exposure times after the frame time


def test_camera_index_outside_the_rig_is_refused(tmp_path):
    s = simulate_stream(np.random.default_rng(1), duration=0.6, rig=make_rig(stereo=True))
    p = write_eqvio(tmp_path / "s.csv", imu=s.imu, rig=s.rig, frames=s.frames)
    text = p.read_text().replace("n_cameras,2", "n_cameras,1")
    p.write_text(text)
    with pytest.raises(DataFormatError, match="'cam'"):
        read_eqvio(p)


def test_bad_arguments_raise_input_error(tmp_path):
    s = simulate_stream(np.random.default_rng(2), duration=0.6)
    with pytest.raises(InputError, match="imu"):
        write_eqvio(tmp_path / "x.csv", imu=None, rig=s.rig, frames=s.frames)
    with pytest.raises(InputError, match="frames"):
        write_eqvio(tmp_path / "x.csv", imu=s.imu, rig=s.rig, frames=[1, 2])
