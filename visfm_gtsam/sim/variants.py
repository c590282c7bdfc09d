"""IMU variants of a rendered folder: the same images, another IMU (unsynchronised clock, other noise).

A user's sensor is rarely EuRoC's: its IMU clock may run ahead of or behind the
cameras', and a consumer-grade IMU is ten times noisier than the ADIS16448, or
states the wrong noise.  :func:`imu_variant` makes such a recording from a
folder written by :func:`visfm_gtsam.sim.rendered.render_sequence` without
rendering again:

1. Read the source: ``sequence.json`` (motion, duration, IMU rate, IMU noise and
   initial biases, seed) and the folder itself (rig, IMU stamps, ground truth).
   Rebuild the continuous trajectory (:func:`.rendered.load_sequence`, or the
   caller's ``motion`` for a folder rendered from a custom one) and check it
   against the source's ground truth.
2. Sample the IMU again through the simulator's one sampler
   (:func:`.scene.sample_imu`) at the source's rate and on the source's IMU
   stamps: the sample stamped ``s`` on the IMU clock measures the motion at true
   time ``s - time_offset``.  Densities and random walks are the source's times
   ``noise_scale``, the initial biases the source's; the random draws come from
   the IMU stream of ``seed`` as :func:`.rendered.make_sequence` derives it, so
   the source's own seed (the default) reuses the source's noise realisation
   (scaled): with ``noise_scale=1`` and ``time_offset=0`` the source's IMU comes
   back exactly.
3. Write ``imu0`` (``data.csv`` and ``sensor.yaml`` stating the noise used, or
   EuRoC's with ``state_noise=False``) and the ground truth on the IMU clock
   (:func:`visfm_gtsam.io.euroc_write.write_euroc`).
4. Camera folders: ``data.csv`` and ``sensor.yaml`` copied, the image folder
   ``data/`` linked (a symlink, hard links or a copy): the images are the
   source's, stamped on the camera clock (= true time).
5. ``variant.json``: the source, the parameters and the noise used, for the
   experiment that evaluates the folder.  No file a reader consumes states the
   offset (no ``timeshift_cam_imu``, no calibration of it): finding it is the
   estimator's job.

Clock convention (Kalibr's sign, the one ``visfm init --json`` reports as
``time_offset``): ``t_imu = t_cam + time_offset``.  An event at true time T is
stamped T on the camera clock and ``T + time_offset`` on the IMU clock; a
positive offset means the IMU clock runs ahead.  The ground truth is on the IMU
clock, like a motion-capture system synchronised to the IMU (EuRoC's): its
sample stamped ``s`` is the state at true time ``s - time_offset``.  All times
s, nanosecond stamps as the source's (same ``t0_ns``), so ``--t0`` selects the
same frames in the source and in every variant.

Edges: the IMU stamps span the source's, so the IMU covers true times
``[-time_offset, duration - time_offset]`` (the analytic motion is defined
outside the rendered interval); after the shift onto the IMU clock the first or
last frames of the recording may fall outside the IMU, as with a real
unsynchronised recording.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from .._checks import check_bool, check_int, describe, finite_scalar
from ..errors import InputError
from ..imu_noise import EUROC_IMU_NOISE, ImuNoiseModel
from ..io.euroc import read_euroc
from ..io.euroc_write import write_euroc
from ..io.groundtruth import GroundTruth
from ..lie import rot_to_quat
from ..types import ImuData
from .rendered import load_sequence
from .scene import ImuNoise, sample_imu
from .trajectory import Trajectory

__all__ = ["ImuVariant", "imu_variant", "read_variant", "LINK_MODES", "VARIANT_FILE"]

#: How :func:`imu_variant` makes the camera images available: a symlink to the source's ``data/`` folder,
#: hard links to its files (same file system), or copies.
LINK_MODES = ("symlink", "hardlink", "copy")

#: The record written next to ``mav0`` (read by :func:`read_variant`, by no data reader).
VARIANT_FILE = "variant.json"

_TRUTH_TOL_M = 1e-6  # rebuilt trajectory against the source's ground truth (written with 17 digits)


@dataclass(frozen=True)
class ImuVariant:
    """What :func:`imu_variant` wrote (``variant.json``).

    source: the source folder (absolute path).  noise_scale: factor on every density and random walk.
    time_offset: s, ``t_imu = t_cam + time_offset``.  seed: the seed of the IMU draws.  state_noise:
    whether ``imu0/sensor.yaml`` states the noise used (else EuRoC's).  link: :data:`LINK_MODES`.
    imu_noise: the noise used, :class:`~visfm_gtsam.sim.scene.ImuNoise` (densities per sqrt(Hz), initial
    biases gtsam sign).  stated_noise: the :class:`~visfm_gtsam.imu_noise.ImuNoiseModel` written to
    ``sensor.yaml``.  imu_rate: Hz.  truth_error: max distance between the rebuilt trajectory and the
    source's ground truth, m (a check; ~1e-15).
    """

    source: str
    noise_scale: float
    time_offset: float
    seed: int
    state_noise: bool
    link: str
    imu_noise: ImuNoise
    stated_noise: ImuNoiseModel
    imu_rate: float
    truth_error: float

    def to_json(self) -> dict:
        d = asdict(self)
        for k in ("imu_noise", "stated_noise"):
            d[k] = {n: list(v) if isinstance(v, tuple) else v for n, v in d[k].items()}
        return d

    @classmethod
    def from_json(cls, d: dict) -> "ImuVariant":
        d = dict(d)
        d["imu_noise"] = ImuNoise(**{k: tuple(v) if isinstance(v, list) else v for k, v in d["imu_noise"].items()})
        d["stated_noise"] = ImuNoiseModel(**d["stated_noise"])
        return cls(**d)


def _imu_rng(seed: int) -> np.random.Generator:
    """The IMU noise stream of ``seed``: the third child of ``SeedSequence(seed)``, as
    :func:`.rendered.make_sequence` draws it (scene, motion, IMU noise, ...)."""
    return np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(4)[2])


def _link_images(src: Path, dst: Path, link: str) -> None:
    if link == "symlink":
        os.symlink(src.resolve(), dst, target_is_directory=True)
        return
    dst.mkdir()
    for f in sorted(src.iterdir()):
        if link == "hardlink":
            os.link(f, dst / f.name)
        else:
            shutil.copy2(f, dst / f.name)


def imu_variant(src, dst, *, noise_scale: float = 1.0, time_offset: float = 0.0, seed: int | None = None,
                state_noise: bool = True, link: str = "symlink", motion: Trajectory | None = None,
                overwrite: bool = False) -> Path:
    """Write ``dst``: the rendered folder ``src`` with its IMU re-sampled (module docstring); returns ``dst``.

    src: a folder written by :func:`visfm_gtsam.sim.rendered.render_sequence` (``sequence.json``
    next to ``mav0``).  dst: the new folder (``dst/mav0``, ``dst/variant.json``).
    noise_scale: factor (>= 0) on the source's four densities and random walks (10: a consumer-grade
    IMU from EuRoC's; 0: noise-free, the biases stay).  time_offset: s, the IMU clock's lead over the
    cameras' (``t_imu = t_cam + time_offset``, Kalibr's sign); at most a quarter of the duration.
    seed: the IMU draws (None: the source's seed, i.e. its noise realisation).  state_noise: True:
    ``imu0/sensor.yaml`` states the noise used; False: EuRoC's ADIS16448
    (:data:`visfm_gtsam.imu_noise.EUROC_IMU_NOISE`), a wrong calibration once ``noise_scale != 1``.
    link: how the images are shared, one of :data:`LINK_MODES`.  motion: the :class:`Trajectory` of a
    folder rendered from a custom one (``sequence.json`` says "custom"); None for named motions.
    overwrite: replace an existing ``dst/mav0``.

    InputError: src not a rendered folder, dst the source itself, an existing dst without overwrite,
    a motion that does not reproduce the source's ground truth, or a bad parameter.
    """
    src_p, dst_p = Path(src), Path(dst)
    info_path = src_p / "sequence.json"
    if not info_path.is_file():
        raise InputError("src", "a folder written by render_sequence (with sequence.json)", repr(str(src_p)))
    noise_scale = finite_scalar("noise_scale", noise_scale, nonneg=True)
    time_offset = finite_scalar("time_offset", time_offset)
    check_int("seed", seed, minimum=0, allow_none=True)
    check_bool("state_noise", state_noise)
    check_bool("overwrite", overwrite)
    if link not in LINK_MODES:
        raise InputError("link", f"one of {', '.join(LINK_MODES)}", describe(link))
    if motion is not None and not isinstance(motion, Trajectory):
        raise InputError("motion", "None or a Trajectory", describe(motion))
    if dst_p.exists() and not dst_p.is_dir():
        raise InputError("dst", "a folder path", f"{str(dst_p)!r} is a file")
    if dst_p.resolve() == src_p.resolve():
        raise InputError("dst", "a folder other than the source", repr(str(dst_p)))
    if (dst_p / "mav0").exists() and not overwrite:
        raise InputError("dst", "a folder without mav0/ (or overwrite=True)", f"{str(dst_p / 'mav0')!r} exists")

    # 1. the source and its motion
    info = json.loads(info_path.read_text())
    duration, rate = float(info["duration"]), float(info["imu_rate"])
    if abs(time_offset) > 0.25 * duration:
        raise InputError("time_offset", f"at most a quarter of the duration (|offset| <= {0.25 * duration:g} s)",
                         repr(time_offset))
    data = read_euroc(src_p)
    if info["motion"] == "custom":
        if motion is None:
            raise InputError("motion", "the Trajectory the folder was rendered with (sequence.json: custom)", "None")
        traj = motion
    else:
        traj = load_sequence(src_p, rig=data.rig).traj if motion is None else motion
    gt = data.ground_truth
    if gt is None:
        raise InputError("src", "a rendered folder with its ground truth", f"{str(src_p)!r} has none")
    truth_error = float(np.abs(traj.position(gt.t) - gt.p_w).max())
    if not truth_error <= _TRUTH_TOL_M:
        raise InputError("motion", f"the source's motion (ground truth within {_TRUTH_TOL_M:g} m)",
                         f"{truth_error:.3g} m away")
    src_noise = ImuNoise(**{k: tuple(v) if isinstance(v, list) else v for k, v in info["imu_noise"].items()})
    noise = src_noise.scaled(noise_scale)
    seed = int(info["seed"]) if seed is None else int(seed)

    # 2. the IMU on the source's stamps, measuring true time s - time_offset
    imu, bg, ba = sample_imu(traj, -time_offset, duration - time_offset, rate, noise, _imu_rng(seed),
                             return_biases=True)
    t_true = imu.t
    t_imu = t_true + time_offset
    t0_ns = int(info["t0_ns"])
    src_ns = data.t0_ns + np.rint(data.imu.t * 1e9).astype(np.int64)
    new_ns = t0_ns + np.rint(t_imu * 1e9).astype(np.int64)
    if src_ns.shape != new_ns.shape or np.any(src_ns != new_ns):
        raise InputError("src", f"IMU stamps every 1/{rate:g} s from t0_ns (the sampler's grid)",
                         f"{src_ns.shape[0]} stamps that differ from the {new_ns.shape[0]} re-sampled ones")

    # 3. imu0 and the ground truth (IMU clock)
    model = replace(noise.model, rate_hz=rate)
    stated = model if state_noise else replace(EUROC_IMU_NOISE, rate_hz=rate)
    truth = GroundTruth(t=t_imu, p_w=traj.position(t_true), q_w=rot_to_quat(traj.rotation(t_true)),
                        v_w=traj.velocity(t_true), gyro_bias=bg, acc_bias=ba)
    if (dst_p / "mav0").exists():
        shutil.rmtree(dst_p / "mav0")
    root = write_euroc(dst_p, imu=ImuData(t_imu, imu.gyro, imu.acc), rig=data.rig, imu_noise=stated,
                       ground_truth=truth, imu_rate_hz=rate, t0_ns=t0_ns)

    # 4. the cameras: the source's files
    mav_src = src_p / "mav0"
    for name in data.camera_names:
        d = root / "mav0" / name
        d.mkdir(exist_ok=True)
        for f in ("sensor.yaml", "data.csv"):
            shutil.copy2(mav_src / name / f, d / f)
        _link_images(mav_src / name / "data", d / "data", link)

    # 5. the record
    rec = ImuVariant(source=str(src_p.resolve()), noise_scale=noise_scale, time_offset=time_offset, seed=seed,
                     state_noise=state_noise, link=link, imu_noise=noise, stated_noise=stated, imu_rate=rate,
                     truth_error=truth_error)
    (root / VARIANT_FILE).write_text(json.dumps(rec.to_json(), indent=1) + "\n")
    return root


def read_variant(folder) -> ImuVariant:
    """The :class:`ImuVariant` record of a folder written by :func:`imu_variant`."""
    path = Path(folder) / VARIANT_FILE
    if not path.is_file():
        raise InputError("folder", f"a folder written by imu_variant (with {VARIANT_FILE})", repr(str(path)))
    return ImuVariant.from_json(json.loads(path.read_text()))
