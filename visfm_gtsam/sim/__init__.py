"""Synthetic scenes that reproduce the paper's set-up (Sec. VI-A/B)."""

from .contamination import CONTAMINATION_MODES, corrupt_tracks
from .scene import (ImuNoise, SimSequence, SimWindow, WindowTruth, distort, make_rig, project_points,
                    sample_imu, simulate_window)
from .trajectory import (Sinusoids, Trajectory, constant_velocity_trajectory, planar_translation_trajectory,
                         pure_rotation_trajectory, static_trajectory, walking_trajectory)

__all__ = ["CONTAMINATION_MODES", "corrupt_tracks", "ImuNoise", "SimSequence", "SimWindow", "WindowTruth", "distort",
           "make_rig", "project_points", "sample_imu", "simulate_window", "Sinusoids", "Trajectory", "constant_velocity_trajectory",
           "planar_translation_trajectory", "pure_rotation_trajectory", "static_trajectory",
           "walking_trajectory"]
