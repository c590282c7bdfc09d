"""Synthetic scenes that reproduce the paper's set-up (Sec. VI-A/B), and synthetic
feature tracks over real EuRoC IMU data (:mod:`.euroc_tracks`)."""

from .contamination import CONTAMINATION_MODES, corrupt_tracks
from .euroc_tracks import EurocTrackWindow, EurocWindowTruth, euroc_frame_times, euroc_stream, euroc_window
from .scene import (ImuNoise, SimSequence, SimWindow, WindowTruth, distort, make_rig, project_points,
                    sample_imu, simulate_window)
from .trajectory import (Sinusoids, Trajectory, constant_velocity_trajectory, planar_translation_trajectory,
                         pure_rotation_trajectory, static_trajectory, walking_trajectory)

__all__ = ["CONTAMINATION_MODES", "corrupt_tracks", "ImuNoise", "SimSequence", "SimWindow", "WindowTruth", "distort",
           "make_rig", "project_points", "sample_imu", "simulate_window", "Sinusoids", "Trajectory",
           "constant_velocity_trajectory",
           "planar_translation_trajectory", "pure_rotation_trajectory", "static_trajectory",
           "walking_trajectory", "EurocTrackWindow", "EurocWindowTruth", "euroc_frame_times", "euroc_stream",
           "euroc_window"]

from .variants import LINK_MODES, ImuVariant, imu_variant, read_variant

__all__ += ["LINK_MODES", "ImuVariant", "imu_variant", "read_variant"]
