"""The front end's gates are hard limits: the largest value that passes is the threshold.

1. Stereo epipolar gate (``FrontendConfig.stereo_epipolar_px``): every stereo
   pair the tracker outputs lies within the threshold of its epipolar line,
   on a plane with a repeated texture where KLT seeded on the epipolar line
   lands on copies of the pattern off it; ``stereo_match`` rejects candidates
   1e-6 px above the threshold and accepts them 1e-6 px below.
2. Forward-backward check (``FrontendConfig.fb_threshold_px``): the tracks
   ``klt_track`` keeps are exactly those whose backward pass succeeded and
   landed within the threshold of the start pixel; every other forward match
   is flagged in ``fb_fail`` and counted in ``FrontendStats.lost_fb``; a
   threshold 1e-9 px below a track's error rejects it, 1e-9 px above keeps it.

Epipolar distances are recomputed here from the rig's extrinsics and OpenCV's
undistortion; forward-backward errors from the backward pass the module
describes (from the forward result, seeded at the start pixel).  With
``klt_levels=1`` that pass has the tracker's own parameters, whatever number of
levels the module picks for it.  Thresholds are placed around these measured
values, so a decision just above or just below is checked on every candidate.
"""

import cv2
import numpy as np
import pytest

from visfm_gtsam.frontend import FeatureTracker, FrontendConfig
from visfm_gtsam.frontend.detect import detect_corners
from visfm_gtsam.frontend.stereo import stereo_match
from visfm_gtsam.frontend.track import inside, klt_track
from visfm_gtsam.sim.planar import PlanarScene, constant_twist, constant_twist_imu, random_texture
from visfm_gtsam.sim.rendered import euroc_like_rig
from visfm_gtsam.types import Camera, Rig

K_HALF = np.array([[229.3, 0, 183.4], [0, 228.7, 124.0], [0, 0, 1.0]])
RADTAN = np.array([-0.283, 0.074, 0.0002, 1.8e-5])

#: Distance from a threshold at which a candidate is "just" above or below it (px).  The gate's
#: own computation and the one here differ by the undistortion solver's 1e-12 px and float64
#: rounding (~1e-13 px), both far below it.
EPI_STEP_PX = 1e-6
#: The same for the forward-backward error: it is the float64 distance of two float32 positions,
#: computed here exactly as the gate computes it (~1e-16 px apart at most).
FB_STEP_PX = 1e-9


# --------------------------------------------------------------------------- helpers


def _epipolar_xy_px(cam0: Camera, camc: Camera, xy0: np.ndarray, xyc: np.ndarray) -> np.ndarray:
    """(n,) distance (px of camera c) of normalized camera-c points xyc to the epipolar lines of
    normalized camera-0 points xy0, from the rig's extrinsics: E = [c_p_0]x c_R_0."""
    c_T_0 = np.linalg.inv(camc.T_imu_cam) @ cam0.T_imu_cam
    R, t = c_T_0[:3, :3], c_T_0[:3, 3]
    tx = np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])
    line = np.c_[xy0, np.ones(len(xy0))] @ (tx @ R).T
    num = np.abs(np.einsum("ni,ni->n", line, np.c_[xyc, np.ones(len(xyc))]))
    return num / np.hypot(line[:, 0], line[:, 1]) * 0.5 * (camc.K[0, 0] + camc.K[1, 1])


def _epipolar_px(cam0: Camera, camc: Camera, uv0: np.ndarray, uvc: np.ndarray) -> np.ndarray:
    """The same for distorted pixels, undistorted by OpenCV to 1e-14 px."""
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)

    def xy(cam, uv):
        dist = np.zeros(4) if cam.dist is None else cam.dist
        return cv2.undistortPoints(np.ascontiguousarray(uv, np.float64).reshape(-1, 1, 2), cam.K, dist,
                                   criteria=crit).reshape(-1, 2)

    return _epipolar_xy_px(cam0, camc, xy(cam0, uv0), xy(camc, uvc))


def _lattice_texture(rng, size: int, a, b, shortest_wavelength: float) -> np.ndarray:
    """(size, size) float in [0, 1]: random cosines periodic on the lattice spanned by a and b (texels)."""
    D = 2 * np.pi * np.linalg.inv(np.array([a, b], float).T).T  # columns: dual lattice basis
    x = np.arange(size, dtype=np.float64)
    acc = np.zeros((size, size))
    for i in range(-8, 9):
        for j in range(-8, 9):
            k = D @ np.array([i, j])
            if (i, j) != (0, 0) and np.linalg.norm(k) <= 2 * np.pi / shortest_wavelength:
                # rng.normal() * cos(kx x + ky y + phase), separated into rows times columns
                amp, ph = rng.normal(), rng.uniform(0, 2 * np.pi)
                acc += amp * (np.outer(np.cos(k[1] * x), np.cos(k[0] * x + ph))
                              - np.outer(np.sin(k[1] * x), np.sin(k[0] * x + ph)))
    return (acc - acc.min()) / (acc.max() - acc.min())


def _spread(values: np.ndarray, n: int) -> np.ndarray:
    """At most n of values, evenly spaced in their sorted order (smallest and largest included)."""
    v = np.sort(values)
    return v[np.unique(np.linspace(0, v.size - 1, n).round().astype(int))] if v.size else v


def _stereo_rig() -> Rig:
    """Half-size EuRoC-like stereo pair (376 x 240, f = 229 px, radial-tangential), 0.11 m baseline."""
    T1 = np.eye(4)
    T1[0, 3] = 0.11
    return Rig((Camera(np.eye(4), K_HALF, RADTAN, 376, 240), Camera(T1, K_HALF, RADTAN, 376, 240)))


@pytest.fixture(scope="module")
def repeated_plane():
    """A plane 3 m away (the seeds at 5 m sit 3.4 px off the true match along the line) with a texture
    that repeats every (10, 0) and (5, 3) px, plus 10 % of an aperiodic texture: a copy 3 px off the
    epipolar line is as near to the seed as the true match."""
    rig = _stereo_rig()
    lat = _lattice_texture(np.random.default_rng(0), 512, (10.0, 0.0), (5.0, 3.0), 3.0)
    assert np.abs(lat[:, 10:] - lat[:, :-10]).max() < 1e-9 and np.abs(lat[3:, 5:] - lat[:-3, :-5]).max() < 1e-9
    rnd = random_texture(np.random.default_rng(1), 512).astype(float) / 255.0
    tex = np.clip(255 * (0.9 * lat + 0.1 * rnd), 0, 255).astype(np.uint8)
    return rig, PlanarScene(rig, tex, depth_m=3.0, texel_m=3.0 / K_HALF[0, 0])


def _stereo_pairs(rig, scene, config, n_frames=3):
    """Epipolar distances (px) of every stereo pair in the frames the tracker returns, and the pixel
    errors of its camera-1 matches against the exact correspondence."""
    omega = np.array([0.05, 0.2, 0.02])
    pose = constant_twist(omega)
    imu = constant_twist_imu(omega, 0.0, n_frames * 0.05)
    tr = FeatureTracker(rig, config)
    dists, errs = [], []
    for k in range(n_frames):
        t = 0.05 * k
        frame = tr.process(t, scene.render(t, pose), imu)
        m0, m1 = frame.cam == 0, frame.cam == 1
        _, f0, f1 = np.intersect1d(frame.point_id[m0], frame.point_id[m1], return_indices=True)
        d_xy = _epipolar_xy_px(rig[0], rig[1], frame.xy[m0][f0], frame.xy[m1][f1])
        # the same pairs from the tracker's pixels
        ids0, uv0 = tr.pixels(0)
        ids1, uv1 = tr.pixels(1)
        _, a, b = np.intersect1d(ids0, ids1, return_indices=True)
        np.testing.assert_array_equal(ids0[a], frame.point_id[m0][f0])
        np.testing.assert_allclose(_epipolar_px(rig[0], rig[1], uv0[a], uv1[b]), d_xy, rtol=0, atol=EPI_STEP_PX)
        dists.append(d_xy)
        errs.append(np.linalg.norm(scene.transfer(uv0[a], 0, t, 1, t, pose) - uv1[b], axis=1))
    return np.concatenate(dists), np.concatenate(errs), tr.stats


# --------------------------------------------------------------------------- stereo epipolar gate


def test_repeated_texture_lures_stereo_matches_off_the_epipolar_line(repeated_plane):
    """The scene has power: with the gate 100x looser, off-line matches pass the left-right check."""
    rig, scene = repeated_plane
    d, err, _ = _stereo_pairs(rig, scene, FrontendConfig(stereo_epipolar_px=150.0))
    off = d > FrontendConfig().stereo_epipolar_px
    assert off.sum() >= 25  # measured 61 of 320 pairs, up to 27 px off the line
    assert np.all(err[off] > 1.0)  # each of them a wrong match (measured >= 2.9 px from the truth)


def test_tracker_stereo_pairs_within_epipolar_gate(repeated_plane):
    """Every stereo pair the tracker outputs is within stereo_epipolar_px of its epipolar line."""
    rig, scene = repeated_plane
    cfg = FrontendConfig()
    d, err, st = _stereo_pairs(rig, scene, cfg)
    assert d.size >= 120  # measured 256 pairs over 3 frames
    assert d.max() <= cfg.stereo_epipolar_px + EPI_STEP_PX  # measured worst 0.47 px
    assert st.stereo_matched == d.size


def _sheared_pair(rng):
    """img0 (240, 376) and imgc: img0 moved 12 px left and v + (-3 + 6 u / 376) px down, so the
    candidates' distances to a horizontal epipolar line spread over [-3, 3] px."""
    tex = random_texture(rng, 1024)
    img0 = np.ascontiguousarray(tex[200:440, 300:676])
    h, w = img0.shape
    M = np.float32([[1.0, 0.0, -12.0], [6.0 / w, 1.0, -3.0]])
    imgc = cv2.warpAffine(img0, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return img0, imgc


def _rectified_pair_cameras(w, h):
    Kp = np.array([[400.0, 0, 0.5 * (w - 1)], [0, 400.0, 0.5 * (h - 1)], [0, 0, 1.0]])
    T1 = np.eye(4)
    T1[0, 3] = 0.11
    return Camera(np.eye(4), Kp, None, w, h), Camera(T1, Kp, None, w, h)


def _euroc_like_cameras(w, h):
    rig = euroc_like_rig(scale=0.5)
    assert (rig[0].width, rig[0].height) == (w, h)
    return rig[0], rig[1]


@pytest.mark.parametrize("make_cams", [_rectified_pair_cameras, _euroc_like_cameras], ids=["rectified", "euroc"])
def test_stereo_match_epipolar_gate_is_sharp(make_cams):
    """Candidates 1e-6 px above stereo_epipolar_px are rejected, 1e-6 px below accepted, at every
    candidate's own distance; with the default threshold the largest accepted is <= 1.5 px."""
    img0, imgc = _sheared_pair(np.random.default_rng(2))
    h, w = img0.shape
    cam0, camc = make_cams(w, h)
    base = FrontendConfig()
    uv0 = detect_corners(img0, np.zeros((0, 2)), 200, base).astype(np.float64)
    seed = np.full_like(uv0, np.nan)
    # the gate off: KLT, the left-right check and cheirality alone decide the candidates
    uvc, cand = stereo_match(img0, imgc, uv0, seed, cam0, camc, FrontendConfig(stereo_epipolar_px=1e6))
    d = np.full(len(uv0), np.inf)
    d[cand] = _epipolar_px(cam0, camc, uv0[cand], uvc[cand])
    if camc.dist is None:  # rectified pinhole pair: the distance is the row difference
        np.testing.assert_allclose(d[cand], np.abs(uvc[cand, 1] - uv0[cand, 1]), rtol=0, atol=1e-9)
    assert cand.sum() >= 80  # measured 107 of 109 corners (both rigs)
    assert np.sum(d > base.stereo_epipolar_px) >= 25  # measured 53 (rectified) / 88 (euroc) above the default gate

    _, ok = stereo_match(img0, imgc, uv0, seed, cam0, camc, base)
    assert np.array_equal(ok, cand & (d <= base.stereo_epipolar_px))
    assert d[ok].max() <= base.stereo_epipolar_px  # measured worst 1.493 (rectified) / 1.482 (euroc) px

    flips = 0
    for dk in _spread(d[cand & (d > 0.05) & (d < 5.0)], 40):
        for thr in (dk - EPI_STEP_PX, dk + EPI_STEP_PX):
            if np.any(np.abs(d - thr) < 0.1 * EPI_STEP_PX):
                continue  # another candidate within rounding of this threshold
            uvt, okt = stereo_match(img0, imgc, uv0, seed, cam0, camc, FrontendConfig(stereo_epipolar_px=float(thr)))
            assert np.array_equal(okt, cand & (d <= thr)), f"threshold {thr:.9f} px"
            np.testing.assert_array_equal(uvt[okt], uvc[okt])
            flips += 1
    assert flips >= 70  # measured 80: 40 candidates, each threshold just above and just below


# --------------------------------------------------------------------------- forward-backward check


def _occluded_pair(rng):
    """img0 (240, 320) and img1: img0 moved by (2.6, -1.7) px, 40 squares (8-20 px) of another
    texture pasted on top (occlusion), grey-level noise sigma 4; FB errors from 0.001 px to 26 px."""
    tex = random_texture(rng, 1024)
    h, w = 240, 320
    img0 = np.ascontiguousarray(tex[100:100 + h, 100:100 + w])
    M = np.float32([[1, 0, 2.6], [0, 1, -1.7]])
    img1 = cv2.warpAffine(img0, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    other = tex[600:600 + h, 600:600 + w]
    for _ in range(40):
        x, y = rng.integers(0, w - 20), rng.integers(0, h - 20)
        s = int(rng.integers(8, 20))
        img1[y:y + s, x:x + s] = other[y:y + s, x:x + s]
    img1 = np.clip(img1 + rng.normal(0, 4, img1.shape), 0, 255).astype(np.uint8)
    return img0, img1


def _fb_oracle(img0, img1, uv0, guess, config):
    """Forward pass (uv1, success) and the FB error of each forward match (inf: backward failed)."""
    win = (config.klt_window, config.klt_window)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, config.klt_iterations, config.klt_epsilon)
    p0 = np.ascontiguousarray(uv0, np.float32).reshape(-1, 1, 2)
    p1, st, _ = cv2.calcOpticalFlowPyrLK(img0, img1, p0, np.ascontiguousarray(guess, np.float32).reshape(-1, 1, 2),
                                         winSize=win, maxLevel=config.klt_levels, criteria=crit,
                                         flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    uv1 = p1.reshape(-1, 2).astype(np.float64)
    fwd = st.reshape(-1).astype(bool) & inside(uv1, img1.shape)
    q0, st_b, _ = cv2.calcOpticalFlowPyrLK(img1, img0, p1, p0.copy(), winSize=win, maxLevel=config.klt_levels,
                                           criteria=crit, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    err = np.linalg.norm(q0.reshape(-1, 2).astype(np.float64) - uv0, axis=1)
    err[~st_b.reshape(-1).astype(bool)] = np.inf
    return uv1, fwd, err


@pytest.fixture(scope="module")
def fb_scene():
    rng = np.random.default_rng(0)
    img0, img1 = _occluded_pair(rng)
    cfg = FrontendConfig(klt_levels=1)
    corners = detect_corners(img0, np.zeros((0, 2)), 300, cfg).astype(np.float64)
    uv0 = corners + rng.uniform(-0.4, 0.4, corners.shape)  # sub-pixel starts, not float32-exact
    return img0, img1, uv0, cfg


def test_klt_keeps_exactly_the_tracks_within_the_fb_threshold(fb_scene):
    """ok = forward success & backward success & FB error <= fb_threshold_px; every other forward
    match is in fb_fail."""
    img0, img1, uv0, cfg = fb_scene
    uv1_ref, fwd, err = _fb_oracle(img0, img1, uv0, uv0, cfg)
    uv1, ok, fb_fail = klt_track(img0, img1, uv0, uv0, cfg)
    np.testing.assert_array_equal(uv1[fwd], uv1_ref[fwd])  # the oracle runs the same forward pass
    assert fwd.sum() >= 150  # measured 172 of 172
    assert np.sum(fwd & (err > cfg.fb_threshold_px)) >= 20  # measured 44 (occluded corners, up to 26 px)
    assert np.array_equal(ok, fwd & (err <= cfg.fb_threshold_px))
    assert np.array_equal(fb_fail, fwd & ~(err <= cfg.fb_threshold_px))
    assert err[ok].max() <= cfg.fb_threshold_px  # measured worst 0.476 px


def test_klt_fb_threshold_is_sharp(fb_scene):
    """At each forward match's own FB error e: a threshold 1e-9 px below e rejects and flags it, one
    1e-9 px above keeps it, and every other track follows the same rule."""
    img0, img1, uv0, cfg = fb_scene
    _, fwd, err = _fb_oracle(img0, img1, uv0, uv0, cfg)
    flips = 0
    for ek in _spread(err[fwd & np.isfinite(err) & (err > 0.01)], 40):
        for thr in (ek - FB_STEP_PX, ek + FB_STEP_PX):
            if np.any(np.abs(err - thr) < 0.1 * FB_STEP_PX):
                continue
            c = FrontendConfig(klt_levels=1, fb_threshold_px=float(thr))
            _, ok, fb_fail = klt_track(img0, img1, uv0, uv0, c)
            assert np.array_equal(ok, fwd & (err <= thr)), f"threshold {thr!r} px"
            assert np.array_equal(fb_fail, fwd & ~(err <= thr)), f"threshold {thr!r} px"
            flips += 1
    assert flips >= 70  # measured 80: 40 tracks from 0.01 to 26 px, each threshold just above and just below


def test_tracker_counts_fb_rejections(fb_scene):
    """FeatureTracker: lost_fb counts the forward matches the FB check rejects, tracked the ones it
    keeps, and no surviving track has an FB error above the threshold."""
    img0, img1, _, base = fb_scene
    h, w = img0.shape
    cam = Camera(np.eye(4), np.array([[300.0, 0, 159.5], [0, 300.0, 119.5], [0, 0, 1.0]]), None, w, h)
    cfg = FrontendConfig(klt_levels=1, stereo=False, equalize=False, max_tracks=300)
    tr = FeatureTracker(Rig((cam,)), cfg)
    tr.process(0.0, [img0])
    ids0, uv0 = tr.pixels(0)
    uv1_ref, fwd, err = _fb_oracle(img0, img1, uv0, uv0, cfg)
    tr.process(0.05, [img1])
    st = tr.stats
    keep = fwd & (err <= cfg.fb_threshold_px)
    assert st.lost_fb == int(np.sum(fwd & ~keep)) >= 20  # measured 45 of 172
    assert st.tracked == int(keep.sum())
    assert st.lost_track == int(np.sum(~fwd))
    ids1, uv1 = tr.pixels(0)
    _, a, b = np.intersect1d(ids0, ids1, return_indices=True)
    assert a.size >= 0.5 * keep.sum()  # measured 127 of 127 survive RANSAC
    assert np.all(keep[a]) and err[a].max() <= cfg.fb_threshold_px
    np.testing.assert_array_equal(uv1[b], uv1_ref[a])
