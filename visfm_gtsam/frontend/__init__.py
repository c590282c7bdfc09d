"""Image front end: images of a rig -> tracked, undistorted feature observations.

``FeatureTracker(rig, config).process(t, images, imu)`` returns one
:class:`visfm_gtsam.types.Frame` per call: stable point ids across frames,
undistorted normalized coordinates and per-observation times (rolling
shutter).  See :mod:`.tracker` for the steps, :class:`FrontendConfig` for
the parameters.
"""

from .config import FrontendConfig, TrackerKind
from .detect import detect_corners
from .geometry import camera_rotation, gyro_rotation, rotate_pixels
from .ransac import RansacResult, essential_ransac, rotation_ransac
from .stereo import epipolar_distance_px, relative_pose, stereo_match
from .track import ecc_track, klt_track
from .tracker import FeatureTracker, FrontendStats, to_gray, track_sequence

__all__ = ["FrontendConfig", "TrackerKind", "FeatureTracker", "FrontendStats", "track_sequence", "to_gray",
           "detect_corners", "klt_track", "ecc_track", "rotation_ransac", "essential_ransac", "RansacResult",
           "stereo_match", "relative_pose", "epipolar_distance_px", "gyro_rotation", "camera_rotation",
           "rotate_pixels"]
