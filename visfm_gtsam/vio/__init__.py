"""Continued VIO: the stream initialisation policy and the iSAM2 smoother.

``initialise`` (one window: closed form -> gates -> LM), ``policy`` (when to
initialise on a stream, then hand over), ``smoother`` (:class:`VioSmoother` on
iSAM2), ``interpolate`` (the final estimate at every frame, numpy only).
"""

from .initialise import INIT_REFINE, InitOutcome, frames_window, initialise_window
from .interpolate import final_estimate, smooth_frames
from .policy import InitPolicyConfig, InitReport, VioConfig, VioPipeline, VioRun, run_vio
from .smoother import FrameEstimate, SmootherConfig, VioSmoother

__all__ = ["INIT_REFINE", "InitOutcome", "frames_window", "initialise_window", "final_estimate", "smooth_frames",
           "InitPolicyConfig", "InitReport", "VioConfig", "VioPipeline", "VioRun", "run_vio", "FrameEstimate",
           "SmootherConfig", "VioSmoother"]
