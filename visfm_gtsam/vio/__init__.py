"""Continued VIO: the configuration tree, the initialisation policy, the pipeline and the smoother.

``config`` (the one configuration tree: frontend, imu, init, smoother), ``initialise`` (one window:
closed form -> gates -> LM), ``init_policy`` (which window, its growth, the time offset: shared by
``visfm init`` and ``visfm vio``), ``pipeline`` (a stream: initialise, then hand over),
``smoother`` (:class:`VioSmoother` on iSAM2), ``interpolate`` (the final estimate at every frame,
numpy only).
"""

from .initialise import INIT_REFINE, InitOutcome, frames_window, initialise_window
from .interpolate import final_estimate, smooth_frames
from .config import ImuConfig, InitConfig, TimeOffsetConfig, VioConfig
from .init_policy import InitDecision, initialise_from
from .pipeline import InitPolicyConfig, InitReport, VioPipeline, VioRun, run_vio
from .keyframes import KeyframeConfig
from .smoother import FrameEstimate, SmootherConfig, VioSmoother, check_frame

__all__ = ["INIT_REFINE", "InitOutcome", "frames_window", "initialise_window", "final_estimate", "smooth_frames",
           "InitPolicyConfig", "InitReport", "VioConfig", "VioPipeline", "VioRun", "run_vio", "FrameEstimate",
           "SmootherConfig", "VioSmoother", "check_frame", "KeyframeConfig", "ImuConfig", "InitConfig",
           "TimeOffsetConfig", "InitDecision", "initialise_from"]
