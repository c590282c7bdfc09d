"""A Rerun recording of a run: :class:`RunLogger`.

A :class:`RunLogger` is a :class:`visfm_gtsam.vio.pipeline.VioObserver`: pass it as ``observer`` to
:func:`visfm_gtsam.vio.run_vio` (what ``visfm vio --rerun`` does), or call its methods from your own
loop (``on_frame``, ``on_estimate``, ``on_init_window``, ``on_init``, ``on_run``,
:meth:`RunLogger.log_init_decision` for ``visfm init``).  The ``rerun`` module is imported when a
logger is made, never by the rest of the package.

Timeline ``time``: the dataset's own clock (``t + t0_abs``, a timestamp; EuRoC's stamps are Unix
time).  Entities (docs/viewer.md):

1. ``world`` (z up, the smoother's gravity-aligned world): ``world/imu`` the online pose (every
   frame), with the rig's cameras ``world/imu/cam<i>`` (static extrinsics and pinhole: the frusta);
   each camera's ``image`` and its tracks ``tracks/live`` (seen in the previous frame), ``tracks/new``
   (new detections), ``tracks/stereo`` (matched into camera i >= 1) and ``tracks/rejected``
   (RANSAC rejects, when the caller passes them), every ``image_every`` frames;
   ``world/trajectory/online`` (the online estimate at the keyframes so far),
   ``world/trajectory/smoothed`` and ``world/keyframes`` (the smoothed keyframe positions and
   camera-0 viewing directions), ``world/landmarks`` (the smoother's window: a marginalised landmark
   is removed), ``world/trajectory/final`` and ``world/truth`` at the end of the run.
2. ``world/init``: the accepted initial state at the window's first keyframe -- gravity from the
   closed form and from LM with the cone of LM's tilt std, the two velocities and the ellipsoid of
   LM's velocity std, the window's points from both.
3. ``init/attempts``: one text line per window solved (size, span, status, reason, tilt std);
   ``init/accepted``: the decision.
4. ``scalars/*``: velocity, accelerometer and gyroscope biases, the time offset (ms), the
   smoother's update time (ms), the number of tracks and of landmarks; ``scalars/truth/velocity``
   and biases from the ground truth when there is one.
"""

from __future__ import annotations

import uuid
from pathlib import Path

import numpy as np

from .._checks import describe, finite_scalar
from ..errors import InputError
from ..metrics import align_yaw_translation
from ..types import Frame, Rig, distort_normalized
from ..vio.pipeline import VioObserver
from ._rerun import require_rerun
from .config import ViewerConfig

__all__ = ["RunLogger", "record_init", "default_blueprint", "TIMELINE", "COLORS"]

#: The timeline of every recording: the dataset's clock.
TIMELINE = "time"

#: Per-frame rows (poses, scalars) buffered per entity before they are sent as one column batch.
_BATCH = 16

#: Colours (RGB) of the track categories and estimates.
COLORS = {"live": (40, 220, 40), "new": (255, 200, 0), "stereo": (0, 170, 255), "rejected": (255, 40, 40),
          "online": (255, 140, 0), "smoothed": (60, 120, 255), "final": (60, 120, 255), "truth": (200, 200, 200),
          "landmarks": (230, 230, 230), "closed_form": (255, 120, 0), "lm": (40, 120, 255)}


def default_blueprint(n_cameras: int, *, eye_controls=None):
    """The layout a recording carries: the 3-D world above the ``n_cameras`` images, the time series
    and the initialisation log on the right.  eye_controls: a ``rerun.blueprint.EyeControls3D`` for the
    3-D view (None: the viewer's own choice).  Save it (``.save(application_id="visfm_gtsam", path=...)``)
    and open it with a recording to change how the viewer shows it."""
    import rerun.blueprint as rrb

    cams = [rrb.Spatial2DView(origin=f"world/imu/cam{i}", name=f"cam{i}") for i in range(n_cameras)]
    series = [rrb.TimeSeriesView(origin=f"scalars/{s}", name=s) for s in
              ("velocity", "acc_bias", "gyro_bias", "time_offset_ms", "update_ms", "tracks")]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial3DView(origin="world", name="world", eye_controls=eye_controls),
                         rrb.Horizontal(*cams), row_shares=[3, 2]),
            rrb.Vertical(*series, rrb.TextLogView(origin="init", name="initialisation")),
            column_shares=[3, 2]),
        collapse_panels=True)


def _cone(apex, axis, length, half_angle, n=24):
    """Line strips of a cone: its rim circle and 4 rays from the apex (axis a unit vector)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    u = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(a, u)
    phi = np.linspace(0.0, 2 * np.pi, n + 1)
    r = length * np.tan(half_angle)
    rim = apex + length * a + r * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * w)
    rays = [np.stack([apex, rim[i]]) for i in range(0, n, n // 4)]
    return [rim, *rays]


class RunLogger(VioObserver):
    """Writes a Rerun recording of a run (module docstring for what it holds).

    rig: the cameras (frusta, track pixels); path: the .rrd file to write, or None with
    ``spawn=True`` to open a viewer; t0_abs: the dataset clock of t = 0, s (``Recording.t0_abs``);
    images: the source's image files (``Recording.images``: ``times`` s, ``paths(i)``), None for
    tracks without images; image_shift: what the frame times add to the image times, s
    (``Recording.time_offset``); truth: ground truth with ``at(t)``, ``t_start``, ``t_end``
    (``Recording.truth``) or None; config: :class:`ViewerConfig`; name: the recording's name.
    Use it as a context manager, or call :meth:`close` at the end.
    """

    def __init__(self, rig: Rig, *, path=None, spawn: bool = False, t0_abs: float = 0.0, images=None,
                 image_shift: float = 0.0, truth=None, config: ViewerConfig | None = None, name: str = "visfm"):
        if not isinstance(rig, Rig):
            raise InputError("rig", "a Rig", describe(rig))
        config = ViewerConfig() if config is None else config
        if not isinstance(config, ViewerConfig):
            raise InputError("config", "None or a ViewerConfig", describe(config))
        if (path is None) == (not spawn):
            raise InputError("path", "a .rrd file to write, or None with spawn=True (open a viewer)",
                             f"path={path!r}, spawn={spawn!r}")
        rr = require_rerun(spawn=spawn)
        self._rr = rr
        self.rig = rig
        self.config = config
        self.t0_abs = finite_scalar("t0_abs", t0_abs)
        self.images = images if config.images else None
        self.image_shift = finite_scalar("image_shift", image_shift)
        self.truth = truth
        self.path = None if path is None else Path(path)
        self.stream = rr.RecordingStream(application_id="visfm_gtsam", recording_id=str(uuid.uuid4()))
        self.stream.set_log_time_enabled(False)
        self.stream.set_log_tick_enabled(False)
        blueprint = self._blueprint()
        if self.path is not None:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self.stream.save(str(self.path), default_blueprint=blueprint)
            except OSError as exc:
                raise InputError("--rerun", "a writable .rrd path", f"{str(self.path)!r} ({exc})") from None
        else:
            self.stream.spawn(default_blueprint=blueprint)
        self.stream.send_recording_name(name)
        self._prev_ids = np.zeros(0, np.int64)   # camera-0 ids of the previous frame
        self._n_frames = 0
        self._n_keyframes = 0
        self._online_kf: list = []
        self._time_offset = None
        self._frame_times: list = []
        self._series: dict = {}  # entity -> (kind, [ns], [value]): per-frame rows sent in columns
        self._closed = False
        self._static()

    @classmethod
    def for_recording(cls, recording, path=None, *, spawn: bool = False, config: ViewerConfig | None = None):
        """A logger for a :class:`visfm_gtsam.recording.Recording`: its rig, clock, image files, time
        offset and ground truth."""
        return cls(recording.rig, path=path, spawn=spawn, t0_abs=recording.t0_abs, images=recording.images,
                   image_shift=recording.time_offset, truth=recording.truth, config=config, name=recording.name)

    # ------------------------------------------------------------------ set-up

    def _blueprint(self):
        return default_blueprint(len(self.rig))

    def _static(self):
        rr, s = self._rr, self.stream
        s.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for i, cam in enumerate(self.rig.cameras):
            T = np.asarray(cam.T_imu_cam, float)
            e = f"world/imu/cam{i}"
            s.log(e, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True)
            if cam.K is not None and cam.width and cam.height:
                s.log(e, rr.Pinhole(image_from_camera=np.asarray(cam.K, float), width=int(cam.width),
                                    height=int(cam.height), camera_xyz=rr.ViewCoordinates.RDF,
                                    image_plane_distance=self.config.frustum_m), static=True)
        names = {"velocity": ["vx", "vy", "vz"], "acc_bias": ["bax", "bay", "baz"],
                 "gyro_bias": ["bgx", "bgy", "bgz"]}
        for k, v in names.items():
            s.log(f"scalars/{k}", rr.SeriesLines(names=v), static=True)

    def _time(self, t: float) -> None:
        self.stream.set_time(TIMELINE, timestamp=np.datetime64(self._ns(t), "ns"))

    def _ns(self, t: float) -> int:
        return int(round((t + self.t0_abs) * 1e9))

    def _push(self, entity: str, kind: str, t: float, value) -> None:
        """A per-frame row (``kind`` "scalars": a vector; "pose": (R, p)), sent with the others of
        its entity in one column batch (:meth:`_flush`): one call per entity every few frames costs
        the run far less than one ``log`` per row."""
        ent = self._series.setdefault(entity, (kind, [], []))
        ent[1].append(self._ns(t))
        ent[2].append(value)
        if len(ent[1]) >= _BATCH:
            self._flush()

    def _flush(self) -> None:
        """Send the buffered per-frame rows (on the timeline at their own times)."""
        rr, s = self._rr, self.stream
        for entity, (kind, ns, vals) in self._series.items():
            if not ns:
                continue
            idx = [rr.TimeColumn(TIMELINE, timestamp=np.array(ns, np.int64).astype("datetime64[ns]"))]
            if kind == "pose":
                cols = rr.Transform3D.columns(mat3x3=np.array([v[0] for v in vals], float).reshape(-1, 3, 3),
                                              translation=np.array([v[1] for v in vals], float).reshape(-1, 3))
            else:
                cols = rr.Scalars.columns(scalars=np.array(vals, float).reshape(len(ns), -1))
            s.send_columns(entity, indexes=idx, columns=cols)
            ns.clear()
            vals.clear()

    # ------------------------------------------------------------------ frames

    def on_frame(self, frame: Frame, rejected_px=None) -> None:
        """A frame's tracks (every frame: their number; every ``image_every`` frames: the images and
        the categorised track pixels).  rejected_px: the camera-0 pixels (n, 2) of the front end's
        RANSAC rejects in this frame, when the caller has them."""
        self._frame_times.append(float(frame.t))
        ids0 = frame.point_id[frame.cam == 0]
        self._push("scalars/tracks", "scalars", frame.t, [float(np.unique(ids0).size)])
        if self._n_frames % self.config.image_every == 0:
            self._time(frame.t)
            self._log_tracks(frame, rejected_px)
        self._n_frames += 1
        self._prev_ids = np.unique(ids0)

    def _log_tracks(self, frame: Frame, rejected_px) -> None:
        rr, s = self._rr, self.stream
        for c, cam in enumerate(self.rig.cameras):
            if cam.K is None:
                continue
            e = f"world/imu/cam{c}/tracks"
            m = frame.cam == c
            uv = distort_normalized(cam, frame.xy[m])
            if c == 0:
                live = np.isin(frame.point_id[m], self._prev_ids)
                s.log(f"{e}/live", rr.Points2D(uv[live], colors=COLORS["live"], radii=2.0))
                s.log(f"{e}/new", rr.Points2D(uv[~live], colors=COLORS["new"], radii=2.5))
                rej = np.zeros((0, 2)) if rejected_px is None else np.asarray(rejected_px, float).reshape(-1, 2)
                s.log(f"{e}/rejected", rr.Points2D(rej, colors=COLORS["rejected"], radii=2.5))
            else:
                s.log(f"{e}/stereo", rr.Points2D(uv, colors=COLORS["stereo"], radii=2.0))
        if self.images is not None:
            times = np.asarray(self.images.times) + self.image_shift
            i = int(np.clip(np.searchsorted(times, frame.t), 0, times.size - 1))
            if i > 0 and abs(times[i - 1] - frame.t) < abs(times[i] - frame.t):
                i -= 1
            if abs(times[i] - frame.t) < 1e-3:
                for c, p in enumerate(self.images.paths(i)):
                    try:
                        s.log(f"world/imu/cam{c}/image", rr.EncodedImage(path=p))
                    except OSError:  # a damaged or missing file: the front end skipped it too
                        pass

    # ------------------------------------------------------------------ estimates

    def on_estimate(self, estimate, smoother=None) -> None:
        """The online estimate of a frame (:class:`FrameEstimate`); on keyframes, every
        ``landmarks_every`` keyframes, the smoother's landmarks and smoothed keyframes (when
        ``smoother`` is given)."""
        rr, s, e = self._rr, self.stream, estimate
        self._push("world/imu", "pose", e.t, (e.R_wb, e.p_w))
        self._push("scalars/velocity", "scalars", e.t, e.v_w)
        self._push("scalars/acc_bias", "scalars", e.t, e.acc_bias)
        self._push("scalars/gyro_bias", "scalars", e.t, e.gyro_bias)
        if e.update_time > 0:
            self._push("scalars/update_ms", "scalars", e.t, [1e3 * e.update_time])
        if not e.keyframe:
            return
        self._time(e.t)
        self._online_kf.append(np.asarray(e.p_w, float))
        if self._time_offset is not None:
            self._push("scalars/time_offset_ms", "scalars", e.t, [1e3 * self._time_offset])
        if self._n_keyframes % self.config.landmarks_every == 0:
            s.log("world/trajectory/online", rr.LineStrips3D([np.array(self._online_kf)], colors=COLORS["online"],
                                                             radii=0.004))
            if smoother is not None:
                self._log_smoother(smoother, e.t)
        self._n_keyframes += 1

    def _log_smoother(self, smoother, t: float) -> None:
        rr, s = self._rr, self.stream
        ids, pts = smoother.landmark_estimates()
        s.log("world/landmarks", rr.Points3D(pts, colors=COLORS["landmarks"], radii=0.01))
        self._push("scalars/landmarks", "scalars", t, [float(ids.size)])
        self._log_keyframes(smoother.keyframe_states())

    def _log_keyframes(self, kfs) -> None:
        rr, s = self._rr, self.stream
        if kfs is None or not len(kfs):
            return
        s.log("world/trajectory/smoothed", rr.LineStrips3D([kfs.p_w], colors=COLORS["smoothed"], radii=0.004))
        z_cam = np.asarray(self.rig.cameras[0].T_imu_cam, float)[:3, 2]
        dirs = np.einsum("nij,j->ni", kfs.R_wb, z_cam) * self.config.frustum_m
        s.log("world/keyframes", rr.Arrows3D(vectors=dirs, origins=kfs.p_w, colors=COLORS["smoothed"],
                                             radii=0.003))

    # ------------------------------------------------------------------ initialisation

    def on_init_window(self, t: float, outcome, attempt: dict) -> None:
        """One initialisation window solved at frame time ``t``: a text line and its tilt std."""
        rr, s = self._rr, self.stream
        self._time(t)
        w = outcome.window
        tilt = attempt.get("tilt_std_deg")
        text = (f"window {attempt['frames']} frames, {attempt['window_s']:.2f} s from t = {w.t0 + self.t0_abs:.3f}"
                f" ({w.t0:.2f} s): {outcome.status}"
                + ("" if outcome.ok else f" ({outcome.reason})")
                + ("" if tilt is None else f"; tilt std {tilt:.3f} deg"))
        s.log("init/attempts", rr.TextLog(text, level="INFO" if outcome.ok else "WARN"))
        if tilt is not None:
            s.log("scalars/init_tilt_std_deg", rr.Scalars([float(tilt)]))

    def on_init(self, report) -> None:
        """The run initialised (:class:`InitReport`): the decision and, for a closed-form start, the
        accepted state with its uncertainty."""
        rr, s = self._rr, self.stream
        self._time(report.t)
        self._time_offset = float(report.time_offset)
        s.log("scalars/time_offset_ms", rr.Scalars([1e3 * self._time_offset]))
        std = "" if report.time_offset_std is None else f" +- {1e3 * report.time_offset_std:.2f}"
        text = (f"initialised by {report.policy} at t = {report.t + self.t0_abs:.3f} after {report.attempts} "
                f"window(s); time offset {1e3 * report.time_offset:+.2f}{std} ms ({report.time_offset_source})")
        s.log("init/accepted", rr.TextLog(text, level="INFO"))
        if report.outcome is not None:
            self.log_outcome(report.outcome)

    def on_time_offset(self, recheck) -> None:
        """The time offset estimated again on a longer window (:class:`TimeOffsetRecheck`): a text entry,
        and the offset scalar from then on when it was applied."""
        rr, s = self._rr, self.stream
        self._time(recheck.t)
        if recheck.applied:
            self._time_offset = float(recheck.time_offset)
            s.log("scalars/time_offset_ms", rr.Scalars([1e3 * self._time_offset]))
        s.log("init/time_offset_recheck", rr.TextLog(recheck.note, level="INFO"))

    def log_outcome(self, outcome) -> None:
        """An accepted :class:`InitOutcome` in the world, at the time of its last keyframe: gravity and
        velocity from the closed form and from LM side by side, the cone of LM's tilt std, the ellipsoid
        of its velocity std, the window's points from both, LM's keyframes."""
        rr, s = self._rr, self.stream
        rres = outcome.refine
        cf = outcome.closed_form
        if rres is None:
            return
        import gtsam
        from gtsam.symbol_shorthand import X

        kt = np.asarray(rres.keyframe_times, float)
        self._time(float(kt[-1]))
        poses = [rres.values.atPose3(X(k)) for k in range(kt.size) if rres.values.exists(X(k))]
        R_w0 = poses[0].rotation().matrix()
        p0 = np.asarray(poses[0].translation(), float)
        L = self.config.frustum_m * 3
        g_lm = R_w0 @ np.asarray(outcome.g0, float)
        g_cf = R_w0 @ np.asarray(cf.g0, float)
        v_lm = R_w0 @ np.asarray(outcome.v0, float)
        v_cf = R_w0 @ np.asarray(cf.v0, float)
        a = self.config.arrow_s
        s.log("world/init/gravity", rr.Arrows3D(
            vectors=[L * g_cf / np.linalg.norm(g_cf), L * g_lm / np.linalg.norm(g_lm)], origins=[p0, p0],
            colors=[COLORS["closed_form"], COLORS["lm"]], labels=["g closed form", "g LM"], radii=0.005))
        tilt = outcome.tilt_std_deg
        if np.isfinite(tilt):
            s.log("world/init/gravity_std", rr.LineStrips3D(_cone(p0, g_lm, L, np.radians(max(tilt, 1e-3))),
                                                            colors=COLORS["lm"], radii=0.002))
        s.log("world/init/velocity", rr.Arrows3D(vectors=[a * v_cf, a * v_lm], origins=[p0, p0],
                                                 colors=[COLORS["closed_form"], COLORS["lm"]],
                                                 labels=["v closed form", "v LM"], radii=0.005))
        cov = np.asarray(rres.cov_velocity0, float)
        if np.all(np.isfinite(cov)):
            w, V = np.linalg.eigh(0.5 * (cov + cov.T))
            R = V if np.linalg.det(V) > 0 else V * np.array([1, 1, -1])
            q = gtsam.Rot3(R).toQuaternion()
            s.log("world/init/velocity_std", rr.Ellipsoids3D(
                centers=[p0 + a * v_lm], half_sizes=[a * np.sqrt(np.maximum(w, 0.0))],
                quaternions=[rr.Quaternion(xyzw=[q.x(), q.y(), q.z(), q.w()])], colors=COLORS["lm"]))
        s.log("world/init/points/lm", rr.Points3D(np.asarray(rres.points, float).reshape(-1, 3) @ R_w0.T + p0,
                                                  colors=COLORS["lm"], radii=0.008))
        s.log("world/init/points/closed_form", rr.Points3D(np.asarray(cf.points, float).reshape(-1, 3) @ R_w0.T + p0,
                                                           colors=COLORS["closed_form"], radii=0.008))
        text = (f"accepted window: {outcome.status}; v0 closed form {np.round(v_cf, 3).tolist()} m/s, "
                f"LM {np.round(v_lm, 3).tolist()} m/s (velocity std {outcome.velocity_std:.3f}); gravity "
                f"tilt std {tilt:.3f} deg; LM {rres.iterations} iterations")
        s.log("init/accepted", rr.TextLog(text, level="INFO"))

    def log_init_decision(self, decision, memo: dict | None = None, frames=None, i0: int = 0) -> None:
        """What ``visfm init`` decided (:class:`InitDecision`): every window solved (from the ``memo``
        passed to :func:`initialise_from`; without it only the accepted one), the accepted state, the
        frames ``frames[i0:]`` the largest window tried spans (tracks and images), and LM's keyframes
        against the ground truth."""
        out = decision.outcome
        span = max([a["window_s"] for a in decision.attempts], default=0.0)
        if frames is not None:
            t_end = float(out.window.t0) + span + 1e-6
            for f in frames[i0:]:
                if f.t > t_end:
                    break
                self.on_frame(f)
        windows = [(k, v) for k, v in (memo or {}).items() if k[0] == "window"]
        if not windows:
            windows = [(None, (out, decision.attempts[0] if decision.attempts else
                               {"frames": decision.frames, "window_s": float(out.window.t_end - out.window.t0),
                                "status": out.status, "tilt_std_deg": None}))]
        for _, (o, rec) in windows:
            self.on_init_window(float(o.window.t_end), o, rec)
        rr, s = self._rr, self.stream
        self._time(float(out.window.t_end))
        self._time_offset = float(decision.time_offset)
        s.log("scalars/time_offset_ms", rr.Scalars([1e3 * self._time_offset]))
        text = (f"decision: {out.status} with the {decision.frames}-frame window"
                + (" (weak)" if decision.weak else "") + ("" if out.ok else f": {out.reason}")
                + f"; time offset {1e3 * decision.time_offset:+.2f} ms ({decision.time_offset_source})")
        s.log("init/accepted", rr.TextLog(text, level="INFO" if out.ok else "WARN"))
        if not out.ok or out.refine is None:
            return
        self.log_outcome(out)
        from gtsam.symbol_shorthand import X

        rres = out.refine
        kt = np.asarray(rres.keyframe_times, float)
        vals = rres.values
        ks = [k for k in range(kt.size) if vals.exists(X(k))]
        p = np.array([vals.atPose3(X(k)).translation() for k in ks])
        R = np.array([vals.atPose3(X(k)).rotation().matrix() for k in ks])
        from ..states import StateTrajectory

        z = np.zeros((len(ks), 3))
        for k in ks:  # the rig at LM's keyframe poses
            self._time(float(kt[k]))
            self.stream.log("world/imu", rr.Transform3D(translation=p[k], mat3x3=R[k]))
        self._log_keyframes(StateTrajectory(kt[ks], R, p, z, z, z))
        self._log_truth(kt[ks], p)

    # ------------------------------------------------------------------ end of run

    def on_run(self, run) -> None:
        """The finished run (:class:`VioRun`): the final (smoothed) estimate at every frame, and the
        ground truth aligned to it as the ATE is (yaw + translation, least squares)."""
        rr, s = self._rr, self.stream
        if not run.estimates:
            return
        final = run.smoothed if run.smoothed is not None else run.online
        self._time(float(final.t[-1]))
        s.log("world/trajectory/final", rr.LineStrips3D([final.p_w], colors=COLORS["final"], radii=0.006))
        if run.keyframes is not None:
            self._log_keyframes(run.keyframes)
        self._log_truth(final.t, final.p_w)

    def _log_truth(self, t, p_est) -> None:
        """Ground truth at the times t (s), aligned to the estimate p_est (n, 3) by the ATE's yaw +
        translation least squares: positions and velocity on the timeline, the whole path."""
        gt = self.truth
        if gt is None:
            return
        t = np.asarray(t, float)
        ok = (t >= gt.t_start) & (t <= gt.t_end)
        if ok.sum() < 3:
            return
        rr, s = self._rr, self.stream
        st = gt.at(t[ok])
        R, d = align_yaw_translation(np.asarray(p_est)[ok], st.p_w)
        p = st.p_w @ R.T + d
        v = st.v_w @ R.T
        ns = np.round((t[ok] + self.t0_abs) * 1e9).astype(np.int64).astype("datetime64[ns]")
        idx = [rr.TimeColumn(TIMELINE, timestamp=ns)]
        s.send_columns("world/truth/position", indexes=idx,
                       columns=rr.Points3D.columns(positions=p).partition([1] * p.shape[0]))
        s.send_columns("scalars/truth/velocity", indexes=idx, columns=rr.Scalars.columns(scalars=v))
        s.send_columns("scalars/truth/acc_bias", indexes=idx, columns=rr.Scalars.columns(scalars=st.acc_bias))
        s.send_columns("scalars/truth/gyro_bias", indexes=idx, columns=rr.Scalars.columns(scalars=st.gyro_bias))
        self._time(float(t[ok][-1]))
        s.log("world/truth/path", rr.LineStrips3D([p], colors=COLORS["truth"], radii=0.004))

    # ------------------------------------------------------------------ closing

    def close(self) -> None:
        """Flush everything to the file (or viewer) and close the recording."""
        if self._closed:
            return
        self._closed = True
        self._flush()
        self.stream.flush()
        self.stream.disconnect()

    def __enter__(self) -> "RunLogger":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def record_init(path, recording, decision, memo: dict | None = None, i0: int = 0, *, image_every: int = 4) -> None:
    """Record what ``visfm init`` decided on ``recording`` from frame ``i0`` into the .rrd file ``path``
    ("" or None: open a viewer): :meth:`RunLogger.log_init_decision` with the windows in ``memo``."""
    with RunLogger.for_recording(recording, path or None, spawn=not path,
                                 config=ViewerConfig(image_every=image_every)) as log:
        log.log_init_decision(decision, memo, recording.frames, i0)
