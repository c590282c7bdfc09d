"""Rendered image sequences written as EuRoC ASL folders, with exact feature tracks.

:func:`make_sequence` builds everything deterministically from one seed, and
:func:`render_sequence` writes it:

1. Split the seed (``np.random.SeedSequence(seed).spawn``) into independent
   streams: scene, motion, IMU noise, pixel noise, tracks.
2. Scene: :func:`.render.make_room_scene`; motion: :func:`.motions.make_motion`
   (or a given :class:`Trajectory`) inside that room.
3. IMU at ``imu_rate`` from the continuous motion through the simulator's one
   sampler (:func:`.scene.sample_imu`): ``measured = true + bias(t) + white``,
   biases starting at the given values and random-walking (``walk / sqrt(rate)``
   per sample), white noise ``density * sqrt(rate)``.
4. Frames every ``1 / fps`` s from t = 0 while the last row is read out before
   ``duration``; per frame every camera rendered by :class:`.render.Renderer`
   and written at once (:func:`visfm_gtsam.io.euroc_write.write_euroc`).
5. Ground truth at the IMU times: pose, velocity and the bias trajectories.
6. Exact tracks (:func:`exact_tracks`): points back-projected from a jittered
   pixel grid of cam0 every ``seed_every`` frames, projected into every frame
   and camera with occlusion (:func:`.render.project_visible`); saved as
   ``exact_tracks.npz`` next to ``mav0`` together with ``sequence.json`` (the
   arguments, so :func:`load_sequence` rebuilds the same sequence).

The default rig is EuRoC-like: 752 x 480, cam0 intrinsics and radial-tangential
distortion of EuRoC's cam0, cam1 placed by EuRoC's cam0 -> cam1 transform
(0.110 m baseline), both looking along body x (z up), a small tilt and lever arm.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from .._checks import describe, finite_scalar, float_array
from ..errors import InputError
from ..imu_noise import EUROC_IMU_NOISE as _EUROC_DENSITIES
from ..imu_noise import ImuNoiseModel
from ..io.euroc_write import DEFAULT_T0_NS, write_euroc
from ..io.groundtruth import GroundTruth
from ..lie import rot_to_quat, so3_exp
from ..types import Camera, ImuData, Rig
from .motions import MOTIONS, make_motion
from .render import RenderConfig, Renderer, Scene, cast_pixels, make_room_scene, project_visible
from .scene import ImuNoise, sample_imu
from .trajectory import Trajectory

__all__ = ["EUROC_LIKE_IMU", "EUROC_IMU_NOISE", "euroc_like_rig", "RenderedSequence", "ExactTracks", "make_sequence",
           "render_sequence", "exact_tracks", "load_exact_tracks", "load_sequence", "correspondences"]

EUROC_LIKE_IMU = ImuNoise.from_model(_EUROC_DENSITIES, gyro_bias=(-0.002, 0.02, 0.08), acc_bias=(-0.02, 0.12, 0.08))
"""The rendered sequences' default IMU: the densities of :data:`visfm_gtsam.imu_noise.EUROC_IMU_NOISE`
(EuRoC's ADIS16448) and initial biases like V1_02's ground truth (gtsam sign), random-walking from there."""

EUROC_IMU_NOISE = EUROC_LIKE_IMU
"""Former name of :data:`EUROC_LIKE_IMU` (it includes biases, unlike :data:`visfm_gtsam.imu_noise.EUROC_IMU_NOISE`)."""

# EuRoC V1_02 cam0 -> cam1 (inv(T_BS_cam0) @ T_BS_cam1)
_T_CAM0_CAM1 = np.array([[0.9999972565, -0.0023171357, -0.0003433931, 0.1100741378],
                         [0.0023120672, 0.9998980485, -0.0140906685, -0.0001566121],
                         [0.0003760081, 0.0140898358, 0.9999006626, 0.0008893828],
                         [0.0, 0.0, 0.0, 1.0]])


def euroc_like_rig(*, scale: float = 1.0, stereo: bool = True, row_time: float = 0.0, model: str = "radtan",
                   dist=None) -> Rig:
    """EuRoC-like rig looking along body x.

    scale: image size and intrinsics scaled (0.25 -> 188 x 120 for fast tests).
    row_time: rolling-shutter readout per row, s.  model "radtan" (default dist:
    EuRoC cam0's k1 k2 p1 p2) or "equidistant" (default dist: a mild fisheye
    k1..k4 = [-0.01, 0.004, -0.002, 0.0005]).  T_imu_cam0: cam z = body x, cam x = -body y,
    tilted by ~2 deg, lever arm (0.06, 0.05, 0.01) m; cam1 by EuRoC's cam0 -> cam1.
    """
    scale = finite_scalar("scale", scale, positive=True)
    if model not in ("radtan", "equidistant"):
        raise InputError("model", "'radtan' or 'equidistant'", describe(model))
    if dist is None:
        dist = [-0.2834, 0.0740, 0.0002, 0.0000176] if model == "radtan" else [-0.01, 0.004, -0.002, 0.0005]
    w, h = max(int(round(752 * scale)), 8), max(int(round(480 * scale)), 8)
    sx, sy = w / 752.0, h / 480.0
    K = np.array([[458.654 * sx, 0.0, (367.215 + 0.5) * sx - 0.5], [0.0, 457.296 * sy, (248.375 + 0.5) * sy - 0.5],
                  [0.0, 0.0, 1.0]])
    R_fwd = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    T0 = np.eye(4)
    T0[:3, :3] = so3_exp(np.radians(2.0) * np.array([0.6, -0.3, 0.74])) @ R_fwd
    T0[:3, 3] = [0.06, 0.05, 0.01]
    cams = [Camera(T0, K=K, dist=dist, width=w, height=h, row_time=row_time, model=model)]
    if stereo:
        T1 = T0 @ _T_CAM0_CAM1
        U, _, Vt = np.linalg.svd(T1[:3, :3])
        T1[:3, :3] = U @ Vt
        cams.append(Camera(T1, K=K, dist=dist, width=w, height=h, row_time=row_time, model=model))
    return Rig(tuple(cams))


@dataclass(frozen=True, eq=False)
class RenderedSequence:
    """A simulated recording (see the module docstring).

    frame_times (F,) s (first row).  imu: measurements (t from 0 s).  gyro_bias,
    acc_bias (K, 3): the true bias at every IMU sample, gtsam sign.  room_size (3,) m.
    """

    scene: Scene
    traj: Trajectory
    rig: Rig
    frame_times: np.ndarray
    imu: ImuData
    gyro_bias: np.ndarray
    acc_bias: np.ndarray
    imu_noise: ImuNoise
    render_config: RenderConfig
    seed: int
    settings: dict

    def ground_truth(self) -> GroundTruth:
        """Pose, velocity and biases of the IMU in the world at the IMU times."""
        t = self.imu.t
        return GroundTruth(t=t, p_w=self.traj.position(t), q_w=rot_to_quat(self.traj.rotation(t)),
                           v_w=self.traj.velocity(t), gyro_bias=self.gyro_bias, acc_bias=self.acc_bias)

    def imu_noise_params(self) -> ImuNoiseModel:
        """The noise model an estimator should assume (:attr:`ImuNoise.model` at the sequence's IMU rate)."""
        return replace(self.imu_noise.model, rate_hz=self.settings["imu_rate"])

    def frames(self, rng: np.random.Generator | None = None):
        """Iterator of (t, (image per camera)) rendered one frame at a time."""
        renderer = Renderer(self.scene, self.rig, self.render_config)
        for t in self.frame_times:
            yield float(t), tuple(renderer.render(self.traj, float(t), c, rng=rng).image for c in range(len(self.rig)))


def make_sequence(*, motion="walking", duration: float = 2.0, fps: float = 20.0, imu_rate: float = 200.0,
                  rig: Rig | None = None, imu_noise: ImuNoise = EUROC_LIKE_IMU, pixel_noise: float = 2.0,
                  seed: int = 0, room_size=(8.0, 6.0, 3.0), texture="mixed", n_boxes: int = 4,
                  texel_size: float = 0.01, supersample: int = 1, vignetting: float = 0.15) -> RenderedSequence:
    """A deterministic :class:`RenderedSequence` (nothing rendered yet).

    motion: a name of :data:`visfm_gtsam.sim.motions.MOTIONS` or a :class:`Trajectory`
    (then it must stay inside the room).  duration s; fps Hz; imu_rate Hz.
    rig: default :func:`euroc_like_rig`.  imu_noise: :class:`ImuNoise` (densities,
    random walks, initial biases; a plain :class:`ImuNoiseModel`: zero initial
    biases), sampled by :func:`.scene.sample_imu`.  pixel_noise: grey-level std.  The remaining
    arguments go to :func:`make_room_scene` and :class:`RenderConfig`.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError("seed", "a non-negative integer", describe(seed))
    duration = finite_scalar("duration", duration, positive=True)
    fps = finite_scalar("fps", fps, positive=True)
    imu_rate = finite_scalar("imu_rate", imu_rate, positive=True)
    if imu_rate < 2 * fps:
        raise InputError("imu_rate", f"at least twice fps ({2 * fps:g} Hz)", repr(imu_rate))
    if not isinstance(imu_noise, ImuNoiseModel):
        raise InputError("imu_noise", "an ImuNoise or an ImuNoiseModel", describe(imu_noise))
    if not isinstance(imu_noise, ImuNoise):
        imu_noise = ImuNoise.from_model(imu_noise)
    rig = euroc_like_rig() if rig is None else rig
    if isinstance(rig, Camera):
        rig = Rig((rig,))
    if not isinstance(rig, Rig):
        raise InputError("rig", "a Rig", describe(rig))
    size = float_array("room_size", room_size, (3,))
    ss = np.random.SeedSequence(int(seed)).spawn(4)
    r_scene, r_motion, r_imu, _ = (np.random.default_rng(s) for s in ss)
    scene = make_room_scene(r_scene, size=size, n_boxes=n_boxes, texture=texture, texel_size=texel_size)
    if isinstance(motion, Trajectory):
        traj = motion
        motion_name = "custom"
    elif isinstance(motion, str) and motion in MOTIONS:
        traj = make_motion(motion, r_motion, size)
        motion_name = motion
    else:
        raise InputError("motion", f"one of {MOTIONS} or a Trajectory", describe(motion))
    readout = max(c.row_time * c.height for c in rig.cameras)
    n_frames = int(np.floor((duration - readout) * fps + 1e-9)) + 1
    if n_frames < 1 or duration - readout < 0:
        raise InputError("duration", f"at least the rolling-shutter readout ({readout:g} s)", repr(duration))
    frame_times = np.arange(n_frames) / fps
    imu, bg, ba = sample_imu(traj, 0.0, duration, imu_rate, imu_noise, r_imu, return_biases=True)
    config = RenderConfig(supersample=supersample, noise_sigma=pixel_noise, vignetting=vignetting)
    settings = dict(motion=motion_name, duration=duration, fps=fps, imu_rate=imu_rate, pixel_noise=float(pixel_noise),
                    seed=int(seed), room_size=size.tolist(), texture=texture if isinstance(texture, str)
                    else list(texture), n_boxes=int(n_boxes), texel_size=float(texel_size),
                    supersample=int(supersample), vignetting=float(vignetting))
    return RenderedSequence(scene=scene, traj=traj, rig=rig, frame_times=frame_times, imu=imu, gyro_bias=bg,
                            acc_bias=ba, imu_noise=imu_noise, render_config=config, seed=int(seed),
                            settings=settings)


@dataclass(frozen=True, eq=False)
class ExactTracks:
    """Ground-truth observations of world points in a rendered sequence.

    Per observation (N,): frame index, cam index, point_id, uv (N, 2) distorted px,
    t (N,) exposure time s (rolling shutter: the point's row time), frame_t (N,) s.
    points_w (M, 3) m world points, indexed by point_id.
    """

    frame: np.ndarray
    cam: np.ndarray
    point_id: np.ndarray
    uv: np.ndarray
    t: np.ndarray
    frame_t: np.ndarray
    points_w: np.ndarray

    def __len__(self) -> int:
        return int(self.frame.shape[0])

    def save(self, path) -> Path:
        path = Path(path)
        np.savez_compressed(path, frame=self.frame, cam=self.cam, point_id=self.point_id, uv=self.uv, t=self.t,
                            frame_t=self.frame_t, points_w=self.points_w)
        return path


def exact_tracks(seq: RenderedSequence, *, n_points: int = 150, seed_every: int = 5, margin_px: float = 8.0,
                 rng: np.random.Generator) -> ExactTracks:
    """Exact tracks of points seeded on a jittered grid of ``n_points`` cam0 pixels every
    ``seed_every`` frames, observed in every frame and camera where visible (unoccluded)."""
    if not isinstance(seq, RenderedSequence):
        raise InputError("seq", "a RenderedSequence", describe(seq))
    if not isinstance(rng, np.random.Generator):
        raise InputError("rng", "a numpy Generator", describe(rng))
    for name, v in (("n_points", n_points), ("seed_every", seed_every)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise InputError(name, "a positive integer", describe(v))
    cam0 = seq.rig[0]
    g = int(np.ceil(np.sqrt(n_points * cam0.width / cam0.height)))
    gy = int(np.ceil(n_points / g))
    pts = []
    for k in range(0, len(seq.frame_times), int(seed_every)):
        us = np.linspace(margin_px, cam0.width - 1 - margin_px, g)
        vs = np.linspace(margin_px, cam0.height - 1 - margin_px, gy)
        uu, vv = np.meshgrid(us, vs)
        uv = np.column_stack([uu.ravel(), vv.ravel()])[:n_points]
        step = np.array([us[1] - us[0] if g > 1 else 1.0, vs[1] - vs[0] if gy > 1 else 1.0])
        uv = uv + rng.uniform(-0.4, 0.4, uv.shape) * step
        uv = np.clip(uv, margin_px, [cam0.width - 1 - margin_px, cam0.height - 1 - margin_px])
        P, _, _, ok = cast_pixels(seq.scene, seq.traj, cam0, float(seq.frame_times[k]), uv)
        pts.append(P[ok])
    P_w = np.concatenate(pts) if pts else np.zeros((0, 3))
    rows = {k: [] for k in ("frame", "cam", "point_id", "uv", "t", "frame_t")}
    ids = np.arange(P_w.shape[0])
    for fi, tf in enumerate(seq.frame_times):
        for ci, cam in enumerate(seq.rig.cameras):
            uv, vis, t = project_visible(seq.scene, seq.traj, cam, float(tf), P_w, margin_px=margin_px)
            n = int(vis.sum())
            rows["frame"].append(np.full(n, fi))
            rows["cam"].append(np.full(n, ci))
            rows["point_id"].append(ids[vis])
            rows["uv"].append(uv[vis])
            rows["t"].append(t[vis])
            rows["frame_t"].append(np.full(n, float(tf)))
    out = {k: np.concatenate(v) if v else np.zeros(0) for k, v in rows.items()}
    return ExactTracks(frame=out["frame"].astype(np.int64), cam=out["cam"].astype(np.int64),
                       point_id=out["point_id"].astype(np.int64), uv=out["uv"].reshape(-1, 2), t=out["t"],
                       frame_t=out["frame_t"], points_w=P_w)


def correspondences(seq: RenderedSequence, frame_i: int, cam_i: int, uv, frame_j: int, cam_j: int):
    """Where pixels uv (n, 2) of (frame_i, cam_i) appear in (frame_j, cam_j): (uv_j (n, 2) px,
    visible (n,)); invisible or off-scene pixels are NaN."""
    uv = float_array("uv", uv, (None, 2))
    P, _, _, ok = cast_pixels(seq.scene, seq.traj, seq.rig[cam_i], float(seq.frame_times[frame_i]), uv)
    out = np.full_like(uv, np.nan)
    vis = np.zeros(uv.shape[0], bool)
    if np.any(ok):
        uvj, v, _ = project_visible(seq.scene, seq.traj, seq.rig[cam_j], float(seq.frame_times[frame_j]), P[ok])
        vis[ok] = v
        out[np.flatnonzero(ok)[v]] = uvj[v]
    return out, vis


def render_sequence(folder, *, motion="walking", duration: float = 2.0, fps: float = 20.0,
                    imu_rate: float = 200.0, rig: Rig | None = None, imu_noise: ImuNoise = EUROC_LIKE_IMU,
                    pixel_noise: float = 2.0, seed: int = 0, tracks: bool = True, overwrite: bool = False,
                    **scene_options) -> Path:
    """Render a sequence and write it as an EuRoC ASL folder with ground truth; returns ``folder``.

    Arguments as :func:`make_sequence` (``scene_options``: room_size, texture,
    n_boxes, texel_size, supersample, vignetting).  Also writes
    ``folder/sequence.json`` (the arguments; a default rig is recorded as such)
    and, with ``tracks``, ``folder/exact_tracks.npz`` (:func:`load_exact_tracks`).
    """
    seq = make_sequence(motion=motion, duration=duration, fps=fps, imu_rate=imu_rate, rig=rig,
                        imu_noise=imu_noise, pixel_noise=pixel_noise, seed=seed, **scene_options)
    r_pix, r_tracks = (np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(6)[4:])
    root = write_euroc(folder, imu=seq.imu, rig=seq.rig, frames=seq.frames(rng=r_pix),
                       imu_noise=seq.imu_noise_params(), ground_truth=seq.ground_truth(), camera_rate_hz=fps,
                       imu_rate_hz=imu_rate, t0_ns=DEFAULT_T0_NS, overwrite=overwrite)
    noise = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(seq.imu_noise).items()}
    info = dict(seq.settings, default_rig=rig is None, imu_noise=noise, t0_ns=DEFAULT_T0_NS)
    (root / "sequence.json").write_text(json.dumps(info, indent=1) + "\n")
    if tracks:
        exact_tracks(seq, rng=r_tracks).save(root / "exact_tracks.npz")
    return root


def load_exact_tracks(folder) -> ExactTracks:
    """The ``exact_tracks.npz`` written by :func:`render_sequence` in ``folder``."""
    path = Path(folder) / "exact_tracks.npz"
    if not path.is_file():
        raise InputError("folder", "a folder written by render_sequence (with exact_tracks.npz)", repr(str(path)))
    with np.load(path) as z:
        return ExactTracks(**{k: z[k] for k in ("frame", "cam", "point_id", "uv", "t", "frame_t", "points_w")})


def load_sequence(folder, rig: Rig | None = None) -> RenderedSequence:
    """Rebuild the :class:`RenderedSequence` of a folder written by :func:`render_sequence` (named
    motions only; pass the ``rig`` when a custom one was used)."""
    path = Path(folder) / "sequence.json"
    if not path.is_file():
        raise InputError("folder", "a folder written by render_sequence (with sequence.json)", repr(str(path)))
    info = json.loads(path.read_text())
    if info["motion"] == "custom":
        raise InputError("folder", "a sequence with a named motion", "a custom Trajectory")
    if not info["default_rig"] and rig is None:
        raise InputError("rig", "the custom Rig the sequence was rendered with", "None")
    noise = ImuNoise(**{k: tuple(v) if isinstance(v, list) else v for k, v in info["imu_noise"].items()})
    keys = ("duration", "fps", "imu_rate", "pixel_noise", "seed", "room_size", "texture", "n_boxes", "texel_size",
            "supersample", "vignetting")
    texture = info["texture"] if isinstance(info["texture"], str) else tuple(info["texture"])
    kw = {k: info[k] for k in keys}
    kw["texture"] = texture
    return make_sequence(motion=info["motion"], rig=rig, imu_noise=noise, **kw)
