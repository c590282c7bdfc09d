"""Dataset readers and writers: the embedded EqVIO CSV, EuRoC ASL folders, TUM trajectories,
Kalibr calibration files and ROS1 / ROS2 bags.

(A whole recording -- IMU, rig and feature tracks from any of these -- is
:func:`visfm_gtsam.recording.load_recording`, a layer above.)

Readers return frozen dataclasses of the core types (:class:`ImuData`,
:class:`Observations`, :class:`Rig`) with times in seconds from the start of
the data and the dataset's own clock kept as ``t0_abs``.  A malformed file
raises :class:`DataFormatError` naming the file and the column, key or line.
"""

from .eqvio import EqvioData, default_eqvio_path, read_eqvio
from .euroc import EurocData, ImuNoiseParams, read_euroc, read_euroc_camera_yaml, read_euroc_imu_yaml
from .groundtruth import GroundTruth, GroundTruthStates
from .kalibr import KalibrCameras, KalibrImu, read_kalibr_camchain, read_kalibr_imu
from .rosbag import RosbagRecording, open_rosbag, write_rosbag
from .tum import TumTrajectory, read_tum, write_tum

__all__ = ["EqvioData", "read_eqvio", "default_eqvio_path", "EurocData", "ImuNoiseParams", "read_euroc",
           "read_euroc_camera_yaml", "read_euroc_imu_yaml", "GroundTruth", "GroundTruthStates",
           "TumTrajectory", "read_tum", "write_tum", "KalibrCameras", "KalibrImu", "read_kalibr_camchain",
           "read_kalibr_imu", "RosbagRecording", "open_rosbag", "write_rosbag"]
