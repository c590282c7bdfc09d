"""Renderer, exact correspondences and room motions against the geometry (noise-free laws)."""

import numpy as np
import pytest

from visfm_gtsam.errors import InputError
from visfm_gtsam.sim.motions import MOTIONS, make_motion, max_wall_clearance_violation
from visfm_gtsam.sim.render import (TEXTURE_KINDS, RenderConfig, Renderer, cast_pixels, cast_rays, make_room_scene,
                                    make_texture, project_visible)
from visfm_gtsam.sim.rendered import euroc_like_rig, make_sequence
from visfm_gtsam.sim.scene import observe, project_points
from visfm_gtsam.sim.trajectory import Sinusoids, Trajectory
from visfm_gtsam.types import Camera, Rig, distort_normalized

ROOM = (8.0, 6.0, 3.0)


@pytest.fixture(scope="module")
def scene():
    return make_room_scene(np.random.default_rng(7), size=ROOM)


@pytest.fixture(scope="module")
def walk():
    return make_motion("walking", np.random.default_rng(3), ROOM)


def _grid(cam, n=12, margin=3.0):
    us = np.linspace(margin, cam.width - 1 - margin, n)
    vs = np.linspace(margin, cam.height - 1 - margin, n)
    uu, vv = np.meshgrid(us, vs)
    return np.column_stack([uu.ravel(), vv.ravel()])


def _bilinear(img, uv):
    img = img.astype(float)
    x0 = np.floor(uv[:, 0]).astype(int)
    y0 = np.floor(uv[:, 1]).astype(int)
    fx, fy = uv[:, 0] - x0, uv[:, 1] - y0
    return ((img[y0, x0] * (1 - fx) + img[y0, x0 + 1] * fx) * (1 - fy)
            + (img[y0 + 1, x0] * (1 - fx) + img[y0 + 1, x0 + 1] * fx) * fy)


def _static(p, yaw=0.0, pitch=0.0):
    return Trajectory(tuple(Sinusoids(float(c)) for c in p), (Sinusoids(yaw), Sinusoids(pitch), Sinusoids(0.0)))


def test_depth_and_hits_match_independent_projection(scene, walk):
    """Global shutter, EuRoC radtan: the hit behind a pixel re-projects onto it (scene.project_points),
    and the depth map is that hit's camera z."""
    rig = euroc_like_rig(scale=0.25)
    cam = rig[0]
    frame = Renderer(scene, rig).render(walk, 0.7, 0)
    uv = _grid(cam).round()
    P, depth, face, ok = cast_pixels(scene, walk, cam, 0.7, uv)
    assert ok.all() and np.all(face >= 0)
    uv_back, z = project_points(walk, cam, P, np.full(len(P), 0.7))
    assert np.abs(uv_back - uv).max() < 1e-6
    np.testing.assert_allclose(z, depth, rtol=1e-9)
    d_map = frame.depth[uv[:, 1].astype(int), uv[:, 0].astype(int)]
    np.testing.assert_allclose(d_map, depth, rtol=2e-5)
    assert frame.image.dtype == np.uint8 and frame.image.shape == (cam.height, cam.width)
    assert frame.depth.dtype == np.float32 and np.all(np.isfinite(frame.depth))


def test_rolling_shutter_pixel_uses_its_row_time(scene):
    """A rolling-shutter row's pixel re-projects through that row's pose (scene.observe's fixed point), not
    the frame-start pose; the rendered depth follows the same per-row pose."""
    rng = np.random.default_rng(11)
    traj = make_motion("head", rng, ROOM)
    rig = euroc_like_rig(scale=0.25, row_time=2e-4)  # 24 ms readout over 120 rows
    cam = rig[0]
    t_frame = 1.3
    uv = _grid(cam)
    P, depth, _, ok = cast_pixels(scene, traj, cam, t_frame, uv)
    assert ok.all()
    uv_rs, vis = observe(traj, cam, P, t_frame, iterations=12)
    assert vis.all() and np.abs(uv_rs - uv).max() < 1e-6
    uv_mine, vis2, t_obs = project_visible(scene, traj, cam, t_frame, P)
    assert vis2.all() and np.abs(uv_mine - uv).max() < 1e-6
    np.testing.assert_allclose(t_obs, t_frame + uv[:, 1] * cam.row_time, atol=1e-9)
    uv_gs, _ = project_points(traj, cam, P, np.full(len(P), t_frame))
    assert np.abs(uv_gs - uv).max() > 0.5  # the row time matters here
    frame = Renderer(scene, rig).render(traj, t_frame, 0)
    gs = Renderer(scene, Rig((Camera(cam.T_imu_cam, cam.K, cam.dist, cam.width, cam.height),))).render(
        traj, t_frame, 0)
    iu = uv.round().astype(int)
    P2, d2, _, _ = cast_pixels(scene, traj, cam, t_frame, iu.astype(float))
    np.testing.assert_allclose(frame.depth[iu[:, 1], iu[:, 0]], d2, rtol=2e-5)
    assert np.abs(frame.depth[-1] - gs.depth[-1]).max() > 1e-3  # last rows differ from a global shutter


def test_equidistant_fisheye_beyond_90_degrees(scene, walk):
    """Equidistant lens whose corners see rays past 90 deg: valid, negative depth there, exact round trip."""
    base = euroc_like_rig(scale=0.25, stereo=False)[0]
    K = np.array([[45.0, 0, 93.5], [0, 45.0, 59.5], [0, 0, 1]])
    cam = Camera(base.T_imu_cam, K=K, dist=[0.01, -0.001, 0.0, 0.0], width=188, height=120,
                 model="equidistant")
    frame = Renderer(scene, Rig((cam,))).render(walk, 0.4, 0)
    assert np.nanmin(frame.depth) < 0  # corner rays look backwards
    uv = _grid(cam, 15, 0.0)
    P, depth, _, ok = cast_pixels(scene, walk, cam, 0.4, uv)
    assert ok.all()
    uv2, vis, _ = project_visible(scene, walk, cam, 0.4, P)
    assert vis.all() and np.abs(uv2 - uv).max() < 1e-6
    front = depth > 0  # same pixels as the public pinhole-equidistant helper
    R_wc = walk.rotation(0.4)[0] @ cam.R_imu_cam
    c_w = walk.position(0.4)[0] + walk.rotation(0.4)[0] @ cam.p_imu_cam
    X = (P[front] - c_w) @ R_wc
    assert np.abs(distort_normalized(cam, X[:, :2] / X[:, 2:]) - uv[front]).max() < 1e-6


def test_reprojection_lands_on_the_texture(walk):
    """Pixels of one frame, reprojected into the next: sub-pixel consistent (< 0.05 px) with a ray cast there,
    the same grey levels, and where an optical-flow tracker finds the texture."""
    import cv2

    seq = make_sequence(motion=walk, duration=1.0, rig=euroc_like_rig(scale=0.5), pixel_noise=0.0, seed=5,
                        vignetting=0.0)
    rend = Renderer(seq.scene, seq.rig, seq.render_config)
    cam = seq.rig[0]
    ta, tb = float(seq.frame_times[6]), float(seq.frame_times[7])
    a = rend.render(seq.traj, ta, 0).image
    b = rend.render(seq.traj, tb, 0).image
    uv = cv2.goodFeaturesToTrack(a, 300, 0.01, 5).reshape(-1, 2).astype(float)
    P, _, _, ok = cast_pixels(seq.scene, seq.traj, cam, ta, uv)
    uvb, vis, _ = project_visible(seq.scene, seq.traj, cam, tb, P[ok], margin_px=10)
    uva = uv[ok][vis]
    uvb = uvb[vis]
    assert len(uvb) > 150
    P2, _, _, ok2 = cast_pixels(seq.scene, seq.traj, cam, tb, uvb)
    back, vis_back, _ = project_visible(seq.scene, seq.traj, cam, ta, P2[ok2])
    assert np.abs(back[vis_back] - uva[ok2][vis_back]).max() < 0.05
    diff = np.abs(_bilinear(a, uva) - _bilinear(b, uvb))
    shuffled = np.abs(_bilinear(a, uva) - _bilinear(b, np.roll(uvb, 7, axis=0)))
    assert np.median(diff) < 4.0 < 20.0 < np.median(shuffled)
    flow, st, _ = cv2.calcOpticalFlowPyrLK(a, b, uva.astype(np.float32).reshape(-1, 1, 2), None,
                                           winSize=(15, 15), maxLevel=2)
    err = np.linalg.norm(flow.reshape(-1, 2) - uvb, axis=1)[st.ravel() == 1]
    assert np.median(err) < 0.15


def test_occlusion_by_pillar(scene):
    """A wall point straight behind the pillar projects into the image but is occluded; the pillar is seen."""
    c = 0.5 * (scene.box_lo[-1] + scene.box_hi[-1])  # the pillar is the last box
    rig = euroc_like_rig(scale=0.25, stereo=False)
    cam = rig[0]
    traj = _static((-2.5, c[1] - cam.p_imu_cam[1], 1.5 - cam.p_imu_cam[2]))
    P_c = cam.p_imu_cam + np.array([-2.5, c[1] - cam.p_imu_cam[1], 1.5 - cam.p_imu_cam[2]])
    wall = np.array([[scene.room_hi[0], P_c[1], P_c[2]]])
    uv, vis, _ = project_visible(scene, traj, cam, 0.0, wall)
    assert not vis[0] and 0 <= uv[0, 0] <= cam.width - 1 and 0 <= uv[0, 1] <= cam.height - 1
    P, depth, face, ok = cast_pixels(scene, traj, cam, 0.0, uv)
    assert ok[0] and face[0] >= 6 and abs(P[0, 0] - scene.box_lo[-1, 0]) < 1e-9  # the pillar's -x face
    uv2, vis2, _ = project_visible(scene, traj, cam, 0.0, P)
    assert vis2[0] and np.abs(uv2 - uv).max() < 1e-6
    frame = Renderer(scene, rig).render(traj, 0.0, 0)
    iu = np.round(uv[0]).astype(int)
    assert abs(frame.depth[iu[1], iu[0]] - depth[0]) < 0.02


def test_cast_rays_hits_the_right_faces(scene):
    o = np.zeros((6, 3)) + [0.0, -2.0, 1.5]
    d = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, -1], [0, 0, 1.0]])
    t, face = cast_rays(scene, o, d)
    assert face[3] in (2,) or face[3] >= 6  # -y wall unless a block stands in front of it
    assert face[4] == 4 and abs(t[4] - 1.5) < 1e-12 and face[5] == 5 and abs(t[5] - 1.5) < 1e-12
    t_out, f_out = cast_rays(scene, [[0.0, 0.0, 10.0]], [[0.0, 0.0, 1.0]])
    assert f_out[0] == -1 and np.isinf(t_out[0])


def test_textures_rich_in_corners():
    """Every texture kind gives FAST many corners on a full EuRoC-size image."""
    import cv2

    fast = cv2.FastFeatureDetector_create(20)
    rig = euroc_like_rig(stereo=False)
    traj = make_motion("walking", np.random.default_rng(0), ROOM)
    for kind in TEXTURE_KINDS:
        sc = make_room_scene(np.random.default_rng(1), texture=kind, n_boxes=2)
        img = Renderer(sc, rig, RenderConfig(noise_sigma=1.0)).render(traj, 1.0, 0,
                                                                       rng=np.random.default_rng(0)).image
        assert len(fast.detect(img)) > 500, kind
        assert img.std() > 25, kind


def test_supersampling_vignetting_and_noise(scene, walk):
    rig = euroc_like_rig(scale=0.25, stereo=False)
    plain = Renderer(scene, rig).render(walk, 0.5, 0)
    ss = Renderer(scene, rig, RenderConfig(supersample=2)).render(walk, 0.5, 0)
    np.testing.assert_allclose(ss.depth, plain.depth, rtol=1e-5)
    assert np.abs(ss.image.astype(float) - plain.image).mean() < 8.0
    vig = Renderer(scene, rig, RenderConfig(vignetting=0.4, gain=1.1)).render(walk, 0.5, 0)
    assert vig.image[0, 0] <= plain.image[0, 0] * 1.1 * 0.6 + 1.5 + 1
    noisy = Renderer(scene, rig, RenderConfig(noise_sigma=3.0)).render(walk, 0.5, 0, rng=np.random.default_rng(0))
    resid = noisy.image.astype(float) - plain.image
    assert 2.5 < resid[(plain.image > 20) & (plain.image < 235)].std() < 3.5


def test_determinism_with_seed():
    s1 = make_room_scene(np.random.default_rng(4), size=(7.0, 6.5, 2.8), texture=("bricks", "checker"))
    s2 = make_room_scene(np.random.default_rng(4), size=(7.0, 6.5, 2.8), texture=("bricks", "checker"))
    s3 = make_room_scene(np.random.default_rng(5), size=(7.0, 6.5, 2.8), texture=("bricks", "checker"))
    assert np.array_equal(s1.atlas, s2.atlas) and np.array_equal(s1.box_lo, s2.box_lo)
    assert not np.array_equal(s1.box_lo, s3.box_lo)
    assert set(s1.kinds) <= {"bricks", "checker"}
    rig = euroc_like_rig(scale=0.25)
    traj = make_motion("flight", np.random.default_rng(2), (7.0, 6.5, 2.8))
    cfg = RenderConfig(noise_sigma=2.0)
    a = Renderer(s1, rig, cfg).render(traj, 0.3, 1, rng=np.random.default_rng(9)).image
    b = Renderer(s2, rig, cfg).render(traj, 0.3, 1, rng=np.random.default_rng(9)).image
    c = Renderer(s1, rig, cfg).render(traj, 0.3, 1, rng=np.random.default_rng(10)).image
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    m1 = make_motion("running", np.random.default_rng(8))
    m2 = make_motion("running", np.random.default_rng(8))
    t = np.linspace(0, 5, 11)
    assert np.array_equal(m1.position(t), m2.position(t))


@pytest.mark.parametrize("name", MOTIONS)
def test_motions_stay_in_the_room_looking_at_walls(name, scene):
    for seed in range(3):
        traj = make_motion(name, np.random.default_rng(seed), ROOM)
        assert max_wall_clearance_violation(traj, ROOM, 1.0, 60.0) == 0.0
        t = np.arange(0.0, 60.0, 0.05)
        p = traj.position(t)
        assert np.hypot(p[:, 0], p[:, 1]).min() > 0.85  # clear of the central pillar
        speed = np.linalg.norm(traj.velocity(t), axis=1).mean()
        assert {"walking": (0.9, 1.5), "running": (2.0, 3.2), "head": (0.4, 0.8), "flight": (0.7, 1.3)}[name][0] \
            < speed < {"walking": 1.5, "running": 3.2, "head": 0.8, "flight": 1.3}[name]
        # optical-axis depth: the camera looks at surfaces, never into one
        cam = euroc_like_rig(scale=0.1, stereo=False)[0]
        R_wc = traj.rotation(t) @ cam.R_imu_cam
        c_w = p + np.einsum("nij,j->ni", traj.rotation(t), cam.p_imu_cam)
        tt, face = cast_rays(scene, c_w, R_wc[:, :, 2])
        assert np.all(face >= 0) and tt.min() > 0.4 and np.median(tt) > 1.5
    w = np.abs(make_motion("head", np.random.default_rng(0)).omega_body(np.arange(0, 20, 0.01))).max()
    assert w > np.radians(120) if name == "head" else True


def test_bad_inputs_name_the_field(scene, walk):
    rng = np.random.default_rng(0)
    cases = [
        (lambda: make_room_scene(rng, texture="marble"), "texture"),
        (lambda: make_room_scene(rng, size=(8.0, 1.0, 3.0)), "size"),
        (lambda: make_room_scene(rng, n_boxes=-1), "n_boxes"),
        (lambda: make_room_scene(0), "rng"),
        (lambda: make_texture("noise", 1, 5, rng), "texture size"),
        (lambda: RenderConfig(supersample=0), "supersample"),
        (lambda: RenderConfig(vignetting=1.5), "vignetting"),
        (lambda: RenderConfig(noise_sigma=-1.0), "noise_sigma"),
        (lambda: Renderer(scene, Rig((Camera(np.eye(4)),))), "rig.cameras[0]"),
        (lambda: Renderer(scene, euroc_like_rig(scale=0.1)).render(walk, 0.0, 2), "cam"),
        (lambda: Renderer(scene, euroc_like_rig(scale=0.1), RenderConfig(noise_sigma=1.0)).render(walk, 0.0, 0),
         "rng"),
        (lambda: Renderer(scene, euroc_like_rig(scale=0.1)).render(walk, float("nan"), 0), "t_frame"),
        (lambda: cast_pixels(scene, walk, euroc_like_rig(scale=0.1)[0], 0.0, np.zeros((3, 3))), "uv"),
        (lambda: project_visible(scene, walk, euroc_like_rig(scale=0.1)[0], 0.0, np.zeros((3, 2))), "P_w"),
        (lambda: make_motion("swimming", rng), "motion"),
        (lambda: make_motion("walking", rng, (3.0, 3.0, 3.0)), "room_size"),
        (lambda: make_motion("walking", None), "rng"),
        (lambda: euroc_like_rig(model="kannala"), "model"),
    ]
    for fn, field in cases:
        with pytest.raises(InputError) as exc:
            fn()
        assert exc.value.field == field, (field, str(exc.value))
