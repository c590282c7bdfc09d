"""Front end on ray-cast images of the textured room (visfm_gtsam.sim.render), exact correspondences.

Room scene with boxes and a pillar (depth variety, occlusion), a walking motion, a stereo
rig with radial distortion, grey-level noise; gyro from the trajectory.  Measured values
are written next to each assertion; thresholds are within 2-3x of them.
"""

import numpy as np
import pytest

render = pytest.importorskip("visfm_gtsam.sim.render")
motions = pytest.importorskip("visfm_gtsam.sim.motions")

from visfm_gtsam.frontend import FeatureTracker, FrontendConfig  # noqa: E402
from visfm_gtsam.sim.scene import make_rig  # noqa: E402
from visfm_gtsam.types import ImuData  # noqa: E402

DIST = np.array([-0.25, 0.07, 0.0, 0.0])


def _sequence(row_time=0.0, n_frames=6, config=None):
    scene = render.make_room_scene(np.random.default_rng(0))
    traj = motions.make_motion("walking", np.random.default_rng(1))
    rig = make_rig(stereo=True, dist=DIST, row_time=row_time)
    ren = render.Renderer(scene, rig, render.RenderConfig(noise_sigma=1.0))
    ti = np.arange(0.0, 1.0, 0.005)
    imu = ImuData(ti, traj.omega_body(ti), traj.specific_force(ti))
    tr = FeatureTracker(rig, config or FrontendConfig())
    rng = np.random.default_rng(3)
    errs, serrs, prev = [], [], None
    for k in range(n_frames):
        t = 0.2 + 0.05 * k
        tr.process(t, [ren.render(traj, t, c, rng=rng).image for c in range(2)], imu)
        ids, uv = tr.pixels(0)
        if prev is not None:
            _, ia, ib = np.intersect1d(prev[0], ids, return_indices=True)
            P, _, _, ok = render.cast_pixels(scene, traj, rig[0], prev[2], prev[1][ia])
            uvx, vis, _ = render.project_visible(scene, traj, rig[0], t, np.where(ok[:, None], P, 0.0))
            m = ok & vis
            errs.append(np.linalg.norm(uvx[m] - uv[ib][m], axis=1))
        ids1, uv1 = tr.pixels(1)
        _, ia, ib = np.intersect1d(ids, ids1, return_indices=True)
        P, _, _, ok = render.cast_pixels(scene, traj, rig[0], t, uv[ia])
        uvx, vis, _ = render.project_visible(scene, traj, rig[1], t, np.where(ok[:, None], P, 0.0))
        m = ok & vis
        serrs.append(np.linalg.norm(uvx[m] - uv1[ib][m], axis=1))
        prev = (ids, uv, t)
    return tr, np.concatenate(errs), np.concatenate(serrs)


def test_rendered_room_stereo_klt():
    tr, err, serr = _sequence()
    assert np.median(err) <= 0.3  # measured 0.093 px
    assert np.percentile(err, 90) <= 0.8  # measured 0.30 px
    assert np.median(serr) <= 0.2  # measured 0.074 px
    st = tr.stats
    assert st.tracked >= 0.75 * 5 * 200  # measured 876 of 1000: 88 % of the camera-0 tracks survive a frame
    assert st.stereo_matched >= 0.7 * st.stereo_attempted  # measured 0.92


def test_rendered_room_rolling_shutter():
    tr, err, serr = _sequence(row_time=40e-6, n_frames=4)
    assert np.median(err) <= 0.3  # measured 0.099 px
    assert np.median(serr) <= 0.2  # measured 0.066 px


def test_kept_undistorted_coordinates_equal_a_fresh_undistortion():
    """The tracker undistorts each pixel once and keeps the result with the track (prediction, RANSAC, stereo and
    the output reuse it): every frame's output equals undistorting the live pixels afresh, bit for bit, through
    tracking, loss, detection and stereo re-matching (radial distortion, rolling shutter)."""
    from visfm_gtsam.types import undistort_pixels

    scene = render.make_room_scene(np.random.default_rng(0))
    traj = motions.make_motion("walking", np.random.default_rng(1))
    rig = make_rig(stereo=True, dist=DIST, row_time=40e-6)
    ren = render.Renderer(scene, rig, render.RenderConfig(noise_sigma=1.0))
    ti = np.arange(0.0, 1.0, 0.005)
    imu = ImuData(ti, traj.omega_body(ti), traj.specific_force(ti))
    tr = FeatureTracker(rig, FrontendConfig(max_tracks=120))
    rng = np.random.default_rng(3)
    for k in range(8):
        t = 0.2 + 0.05 * k
        fr = tr.process(t, [ren.render(traj, t, c, rng=rng).image for c in range(2)], imu)
        for c in range(2):
            ids, uv = tr.pixels(c)
            xy = undistort_pixels(rig[c], uv)
            rows = fr.cam == c
            assert ids.size > 50 and np.array_equal(fr.point_id[rows], ids)
            assert np.array_equal(fr.xy[rows], xy)
    assert tr.stats.detected > 120 and tr.stats.lost_track + tr.stats.lost_fb + tr.stats.rejected_ransac > 0
