"""visfm_gtsam: closed-form visual-inertial initialisation for GTSAM-based VIO.

The p2o solver of Evangelidis & Micusik ("Revisiting visual-inertial
structure-from-motion for odometry and SLAM initialization") and the o2o
baseline of Martinelli / Kaiser et al., a GTSAM graph seeded from them,
Levenberg-Marquardt refinement and an iSAM2 hand-off.

Stages (subpackages), in pipeline order: ``frontend`` (images -> tracks),
``closed_form`` (p2o / o2o, numpy only), ``graph`` (GTSAM window graph, LM,
hand-off), ``vio`` (stream policy and iSAM2 smoother), ``cli``; beside them
``io`` (readers / writers), ``sim`` (simulator) and ``experiments``.  See
docs/design.md.
"""

import logging as _logging

from .closed_form import DEFAULT_GATES, NO_GATES, OutlierConfig, QualityGates, solve_o2o, solve_p2o
from .closed_form.gyro_bias import GyroBiasEstimate, estimate_gyro_bias
from .errors import ConfigError, DataFormatError, DegenerateWindowError, InputError, VisfmError
from .imu_noise import EUROC_IMU_NOISE, ImuNoiseModel
from .kinematics import ImuKinematics, KinematicTerms
from .states import StateTrajectory
from .types import (Camera, ClosedFormDiagnostics, ClosedFormResult, Frame, ImuData, Observations, Rig, Status, Window,
                    frames_from_observations, observations_from_frames, observations_from_pixels)

__version__ = "0.1.0"

_logging.getLogger(__name__).addHandler(_logging.NullHandler())

#: GTSAM-side names (and the kernels' warm-up, which imports the simulator), imported on
#: first use so that ``import visfm_gtsam`` (and the closed form) never imports gtsam.
_LAZY = {
    "refine": "graph.refine", "RefineConfig": "graph.refine", "RefineResult": "graph.refine",
    "IterationRecord": "graph.refine", "GraphConfig": "graph.build",
    "build_graph": "graph.build", "export_for_smoother": "graph.export", "HandOff": "graph.export",
    "VioSmoother": "vio.smoother", "SmootherConfig": "vio.smoother", "FrameEstimate": "vio.smoother",
    "run_vio": "vio.pipeline", "VioConfig": "vio.config", "VioPipeline": "vio.pipeline",
    "InitPolicyConfig": "vio.pipeline", "InitConfig": "vio.config", "ImuConfig": "vio.config",
    "initialise_from": "vio.init_policy", "InitDecision": "vio.init_policy",
    "initialise_window": "vio.initialise", "InitOutcome": "vio.initialise",
    "load_recording": "recording", "Recording": "recording",
    "warm_up": "warmup", "WarmUp": "warmup",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_LAZY))

__all__ = [
    "ImuData", "Camera", "Rig", "Observations", "Window", "Frame", "observations_from_pixels",
    "frames_from_observations", "observations_from_frames",
    "solve_p2o", "solve_o2o", "ClosedFormResult", "ClosedFormDiagnostics", "Status",
    "QualityGates", "DEFAULT_GATES", "NO_GATES", "OutlierConfig", "ImuKinematics", "KinematicTerms",
    "VisfmError", "InputError", "DataFormatError", "ConfigError", "DegenerateWindowError",
    "estimate_gyro_bias", "GyroBiasEstimate", "StateTrajectory", "ImuNoiseModel", "EUROC_IMU_NOISE", *_LAZY,
]
