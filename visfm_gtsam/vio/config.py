"""The one configuration tree of every entry point: front end, IMU, initialisation, smoother.

``visfm init``, ``visfm vio`` and ``visfm track`` (``--config FILE``, ``--set section.key=value``)
and the Python API (one ``config=`` argument) all take a :class:`VioConfig`:

==========  ==========================================================================
section     what it holds
==========  ==========================================================================
frontend    :class:`visfm_gtsam.frontend.FrontendConfig` (detection, KLT, RANSAC, stereo)
imu         :class:`ImuConfig`: the IMU noise (each value None = the calibration's stated
            value, else EuRoC's), the gravity magnitude
init        :class:`InitConfig`: the window and its growth schedule, the tilt-std limit,
            the solver, the gates, LM, the time-offset search, the static start
smoother    :class:`visfm_gtsam.vio.smoother.SmootherConfig` (keyframes, landmarks, lag)
==========  ==========================================================================

Resolution (:meth:`VioConfig.resolved`): the IMU noise the calibration states (``imu0/sensor.yaml``,
Kalibr's ``imu.yaml``) fills every ``imu`` value the configuration leaves at None; without a
calibration EuRoC's ADIS16448 values do (:data:`visfm_gtsam.imu_noise.EUROC_IMU_NOISE`).  The
resolved noise is written into every stage that weighs IMU data -- the LM window graph
(``init.refine.graph.imu``) and the smoother (``smoother.imu``) -- so no stage keeps a copy of its
own.  With ``imu.noise_from_rest`` (the default) and the recording's IMU stream given, a span of the
stream at rest raises that noise to what the sensor shows there, vibration included
(:func:`visfm_gtsam.imu_noise.measure_rest_noise`; the summary and ``imu_noise`` say so).  The
resolved tree is written beside every output (``*_config.yaml``).

Presets (``configs/*.yaml``) state only what they change; every other value is the default here.
The former section name ``policy`` (before the tree had an ``init`` section) is still read, in
files and in ``--set policy.key=value``, as ``init``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from .._checks import check_bool, check_int, describe, finite_scalar
from ..closed_form import QualityGates
from ..closed_form.gates import BASELINE_MIN_M
from ..config import apply_overrides, from_mapping, load_yaml
from ..errors import ConfigError, InputError
from ..frontend.config import FrontendConfig
from ..graph.refine import RefineConfig
from ..imu_noise import EUROC_IMU_NOISE, ImuNoiseModel, floor_at_rest, measure_rest_noise
from .initialise import INIT_REFINE
from .smoother import SmootherConfig

__all__ = ["ImuConfig", "TimeOffsetConfig", "InitConfig", "VioConfig", "SECTION_ALIASES", "load_vio_config"]

#: Former section names, still read as the current ones.
SECTION_ALIASES = {"policy": "init"}

_NOISE_FIELDS = ("gyro_noise_density", "gyro_random_walk", "acc_noise_density", "acc_random_walk")


@dataclass(frozen=True)
class ImuConfig:
    """The IMU section.  Noise values in the Kalibr units (:mod:`visfm_gtsam.imu_noise`):
    gyro_noise_density rad/s/sqrt(Hz), gyro_random_walk rad/s^2/sqrt(Hz), acc_noise_density
    m/s^2/sqrt(Hz), acc_random_walk m/s^3/sqrt(Hz); each None = the calibration's stated value,
    else EuRoC's.  integration_sigma: gtsam's integration uncertainty, m/s^2/sqrt(Hz).
    gravity: magnitude enforced by the closed form and used by every graph, m/s^2.
    noise_from_rest: when the recording's IMU stream has a span at rest (>= 2 s), raise the noise
    to the level it shows there if that is more than 1.5x higher (:func:`visfm_gtsam.imu_noise.floor_at_rest`:
    a datasheet density is a bench value; on the MAV of EuRoC the rotors make it 7-8x)."""

    gyro_noise_density: float | None = None
    gyro_random_walk: float | None = None
    acc_noise_density: float | None = None
    acc_random_walk: float | None = None
    integration_sigma: float = EUROC_IMU_NOISE.integration_sigma
    gravity: float = 9.81
    noise_from_rest: bool = True

    def __post_init__(self):
        check_bool("imu.noise_from_rest", self.noise_from_rest)
        for name in _NOISE_FIELDS:
            finite_scalar(f"imu.{name}", getattr(self, name), positive=True, allow_none=True)
        finite_scalar("imu.integration_sigma", self.integration_sigma, positive=True)
        finite_scalar("imu.gravity", self.gravity, positive=True)

    def noise(self, stated: ImuNoiseModel | None = None) -> ImuNoiseModel:
        """The noise the estimators use: the values set here, the rest from ``stated`` (a calibration's
        usable noise), else EuRoC's.  ``source``: "caller" when any value is set here, else
        "calibration" (``path`` names the file) or "default"."""
        if stated is not None and not isinstance(stated, ImuNoiseModel):
            raise InputError("stated", "None or an ImuNoiseModel", describe(stated))
        use_stated = stated is not None and stated.usable
        base = stated if use_stated else EUROC_IMU_NOISE
        set_here = {n: getattr(self, n) for n in _NOISE_FIELDS if getattr(self, n) is not None}
        source = "caller" if set_here else ("calibration" if use_stated else "default")
        return dataclasses.replace(base, **set_here, integration_sigma=self.integration_sigma, source=source,
                                   path=base.path if use_stated and not set_here else None)


@dataclass(frozen=True)
class TimeOffsetConfig:
    """The camera-IMU time offset (Kalibr's sign: t_imu = t_cam + offset, s).

    estimate: find it in the closed form (:func:`visfm_gtsam.closed_form.time_offset.estimate_time_offset`,
    jointly with the gyroscope bias) on the first initialisation window; when the window cannot
    observe it, the calibration's value (or ``prior``) is kept and the output says so.
    single_camera: estimate it on a single-camera rig too.  Off by default: with one camera the p2o
    residual's minimum moves with the pixel noise (a bias growing as its square, several ms at
    0.5 px: tests/closed_form/test_time_offset.py), which the estimate's std does not show; a
    rig with a baseline fixes the scale and the estimate stays within ~1 ms.
    acc_bias: search with the accelerometer bias in the closed form (the 9x9 model), whatever
    ``init.acc_bias`` says: an unmodelled bias is absorbed by the offset (a synchronised rendered
    stereo folder with EuRoC-like biases gave -4.75 ms at 17 sigma without it, within 0.4 ms with it:
    tests/e2e/test_sensor_truth.py, scripts/sensor_truth_table.py).
    search: the range searched around the prior, s.  prior: a known offset, s (None: the
    calibration's ``timeshift_cam_imu``, 0 without one); the estimate is the total offset.
    min_shift (s) and significance (sigmas): an observable estimate replaces the prior only when it
    differs from it by more than both ``min_shift`` and ``significance`` times its std; a smaller
    difference is within the estimate's own error and the prior stays (the outputs say so).
    recheck_after: ``visfm vio`` estimates the offset once more, on a longer window, when this many
    seconds of frames have passed since initialisation (None, the default: never -- the estimate's
    std treats the IMU as exact and is overconfident on a noisy one, docs/configuration.md; a
    single camera only with ``single_camera``), and applies it to the frames
    that follow when it differs significantly (same rule as above) from the offset in force;
    recheck_frames: that window's frames, every ``recheck_stride``-th frame of the recent ones
    (21 every 4th: 4 s at 20 Hz, twice the first window).  The gyroscope bias starts from the
    smoother's."""

    estimate: bool = True
    single_camera: bool = False
    acc_bias: bool = True
    search: tuple[float, float] = (-0.05, 0.05)
    prior: float | None = None
    min_shift: float = 0.001
    significance: float = 3.0
    recheck_after: float | None = None
    recheck_frames: int = 21
    recheck_stride: int = 4

    def __post_init__(self):
        check_bool("init.time_offset.estimate", self.estimate)
        check_bool("init.time_offset.single_camera", self.single_camera)
        check_bool("init.time_offset.acc_bias", self.acc_bias)
        lo, hi = (finite_scalar(f"init.time_offset.search[{i}]", v) for i, v in enumerate(self.search))
        if not lo < 0.0 < hi:
            raise InputError("init.time_offset.search", "[lo, hi] with lo < 0 < hi (s, around the prior)",
                             repr(tuple(self.search)))
        object.__setattr__(self, "search", (lo, hi))
        finite_scalar("init.time_offset.prior", self.prior, allow_none=True)
        finite_scalar("init.time_offset.min_shift", self.min_shift, nonneg=True)
        finite_scalar("init.time_offset.significance", self.significance, nonneg=True)
        finite_scalar("init.time_offset.recheck_after", self.recheck_after, nonneg=True, allow_none=True)
        check_int("init.time_offset.recheck_frames", self.recheck_frames, minimum=3, expected="an integer >= 3")
        check_int("init.time_offset.recheck_stride", self.recheck_stride, minimum=1, expected="an integer >= 1")

    def applies_to(self, baseline: float) -> bool:
        """Whether the offset is estimated on a rig whose largest camera baseline is ``baseline`` m: on
        a rig with a baseline, on a single camera only with ``single_camera``."""
        return self.single_camera or baseline > BASELINE_MIN_M

    def significant(self, change: float, std: float) -> bool:
        """Whether an estimate ``change`` s away from the offset in force, with standard deviation ``std``
        s, replaces it: ``|change| > max(min_shift, significance x std)``."""
        return abs(change) > max(self.min_shift, self.significance * std)


@dataclass(frozen=True)
class InitConfig:
    """The initialisation policy of ``visfm init``, ``visfm vio`` and :func:`initialise_from`.

    Window: ``window_frames`` frames every ``window_stride``-th (15 every 3rd: 2.1 s at 20 Hz),
    then the sizes of ``grow_frames`` (same stride: 3.0, 4.05, 6.0 s) while the window is refused
    or LM's marginal gravity-direction std exceeds ``max_tilt_std_deg`` (docs/real_data.md).  On a
    stream (``visfm vio``) an attempt is made every ``try_every`` frames; a stream cannot wait for
    the whole schedule's frames as a recording can, so once a window has passed every gate but not
    the tilt limit it waits at most ``stream_max_wait`` s for a larger one to arrive, then accepts
    the best so far (flagged weak); a start refused at every size moves on to the newest frames.
    solver "p2o" | "o2o"; estimate_gyro_bias: b_g by the p2o residual first; acc_bias: the 9x9
    closed form; gates: the closed form's quality gates;
    refine: LM on the window (its ``graph.imu`` is filled from the ``imu`` section);
    time_offset: :class:`TimeOffsetConfig`.  Static start (``visfm vio``): at rest over
    ``static_window`` s -- image motion below ``static_px`` with at least ``static_min_tracks``
    tracks and 50 ms specific-force means varying less than ``static_vibration_acc_std`` m/s^2, or
    without tracks raw IMU standard deviations below ``static_acc_std`` m/s^2 and
    ``static_gyro_std`` rad/s.  max_attempts: closed-form attempts before giving up (None: no limit).
    hand_over_imu_noise: the smoother of ``visfm vio`` continues with the IMU noise of the accepted
    window's graph -- the stated noise times the window's estimated scale (``imu_noise_scale``,
    docs/consistency.md; 1 when the window did not reject the stated noise) -- instead of the stated
    noise alone.
    """

    window_frames: int = 15
    window_stride: int = 3
    grow_frames: tuple[int, ...] = (21, 28, 41)
    max_tilt_std_deg: float = 0.15
    try_every: int = 2
    stream_max_wait: float = 1.0
    solver: str = "p2o"
    estimate_gyro_bias: bool = True
    acc_bias: bool = False
    gates: QualityGates = field(default_factory=QualityGates)
    refine: RefineConfig = INIT_REFINE
    time_offset: TimeOffsetConfig = field(default_factory=TimeOffsetConfig)
    static_init: bool = True
    static_window: float = 0.5
    static_acc_std: float = 0.08
    static_gyro_std: float = 0.01
    static_px: float = 1.0
    static_min_tracks: int = 10
    static_vibration_acc_std: float = 0.3
    max_attempts: int | None = None
    hand_over_imu_noise: bool = True

    def __post_init__(self):
        check_int("init.window_frames", self.window_frames, minimum=3, expected="an integer >= 3")
        for name in ("window_stride", "try_every"):
            check_int(f"init.{name}", getattr(self, name), minimum=1, expected="a positive integer")
        grow = tuple(self.grow_frames or ())
        for i, f in enumerate(grow):
            check_int(f"init.grow_frames[{i}]", f, minimum=3, expected="window sizes in frames (integers >= 3)")
        object.__setattr__(self, "grow_frames", tuple(sorted(set(grow))))
        finite_scalar("init.max_tilt_std_deg", self.max_tilt_std_deg, positive=True)
        finite_scalar("init.stream_max_wait", self.stream_max_wait, nonneg=True)
        if self.solver not in ("p2o", "o2o"):
            raise InputError("init.solver", "'p2o' or 'o2o'", repr(self.solver))
        check_int("init.static_min_tracks", self.static_min_tracks, minimum=1)
        for name in ("static_window", "static_acc_std", "static_gyro_std", "static_px", "static_vibration_acc_std"):
            finite_scalar(f"init.{name}", getattr(self, name), positive=True)
        for name in ("estimate_gyro_bias", "acc_bias", "static_init", "hand_over_imu_noise"):
            check_bool(f"init.{name}", getattr(self, name))
        if not isinstance(self.gates, QualityGates):
            raise InputError("init.gates", "a QualityGates", describe(self.gates))
        if not isinstance(self.refine, RefineConfig):
            raise InputError("init.refine", "a RefineConfig", describe(self.refine))
        if not isinstance(self.time_offset, TimeOffsetConfig):
            raise InputError("init.time_offset", "a TimeOffsetConfig", describe(self.time_offset))
        check_int("init.max_attempts", self.max_attempts, minimum=0, allow_none=True)

    @property
    def sizes(self) -> tuple[int, ...]:
        """The window sizes tried in turn, frames: ``window_frames``, then the larger ``grow_frames``."""
        return (self.window_frames, *(f for f in self.grow_frames if f > self.window_frames))


@dataclass(frozen=True)
class VioConfig:
    """The one configuration tree (module docstring): sections frontend, imu, init, smoother.

    smoother_tracks: after initialisation the smoother gets at most this many tracks of each
    frame (the oldest ones -- the smallest point ids of camera 0 --, with every camera's
    observations of them; None: all).  The closed form uses every track.
    """

    frontend: FrontendConfig = field(default_factory=FrontendConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    init: InitConfig = field(default_factory=InitConfig)
    smoother: SmootherConfig = field(default_factory=SmootherConfig)
    smoother_tracks: int | None = 120

    def __post_init__(self):
        for name, cls in (("frontend", FrontendConfig), ("imu", ImuConfig), ("init", InitConfig),
                          ("smoother", SmootherConfig)):
            if not isinstance(getattr(self, name), cls):
                raise InputError(name, f"a {cls.__name__}", describe(getattr(self, name)))
        check_int("smoother_tracks", self.smoother_tracks, minimum=1, allow_none=True)

    @property
    def gravity(self) -> float:
        """The gravity magnitude, m/s^2 (``imu.gravity``)."""
        return self.imu.gravity

    @property
    def policy(self) -> InitConfig:
        """The former name of the ``init`` section."""
        return self.init

    def resolved(self, stated_noise: ImuNoiseModel | None = None, imu=None) -> "VioConfig":
        """The tree with the IMU noise resolved (:meth:`ImuConfig.noise`) and written into the LM graph
        and the smoother: what every stage then reads.  imu: the recording's IMU stream (an
        ``ImuData``); with ``imu.noise_from_rest`` its span at rest, if any, raises the noise
        (:func:`visfm_gtsam.imu_noise.floor_at_rest`)."""
        noise = self.imu.noise(stated_noise)
        if imu is not None and self.imu.noise_from_rest:
            rest = measure_rest_noise(imu.t, imu.gyro, imu.acc, gravity=self.imu.gravity)
            noise = floor_at_rest(noise, rest, max_scale=self.init.refine.imu_scale_bounds[1])
        refine = dataclasses.replace(self.init.refine, graph=dataclasses.replace(self.init.refine.graph, imu=noise))
        return dataclasses.replace(self, init=dataclasses.replace(self.init, refine=refine),
                                   smoother=dataclasses.replace(self.smoother, imu=noise))

    @property
    def imu_noise(self) -> ImuNoiseModel:
        """The noise the stages use (after :meth:`resolved`: the resolved one)."""
        return self.smoother.imu


def _rename_aliases(data: dict) -> dict:
    """A top-level mapping with the former section names (:data:`SECTION_ALIASES`) and the former
    top-level ``gravity`` moved to where they live now."""
    out = dict(data)
    for old, new in SECTION_ALIASES.items():
        if old in out:
            if new in out:
                raise ConfigError(old, f"either '{old}' (the former name) or '{new}', not both", "both given")
            out[new] = out.pop(old)
    if "gravity" in out:
        imu = dict(out.get("imu") or {})
        imu.setdefault("gravity", out.pop("gravity"))
        out["imu"] = imu
    return out


def _rename_override(text: str) -> str:
    key, sep, value = text.partition("=")
    head, dot, rest = key.strip().partition(".")
    if head in SECTION_ALIASES and dot:
        return f"{SECTION_ALIASES[head]}.{rest}{sep}{value}"
    if key.strip() == "gravity" and sep:
        return f"imu.gravity={value}"
    return text


def load_vio_config(path=None, overrides=(), *, base: VioConfig | None = None) -> VioConfig:
    """The tree from ``base`` (default :class:`VioConfig`), updated by the YAML file ``path`` (only what
    it states), then by ``section.key=value`` overrides; unknown keys are a :class:`ConfigError` that
    lists the valid ones.  The former section ``policy`` reads as ``init``."""
    cfg = base if base is not None else VioConfig()
    if path is not None:
        cfg = from_mapping(VioConfig, _rename_aliases(load_yaml(path)), base=cfg)
    return apply_overrides(cfg, [_rename_override(o) for o in overrides or ()])
