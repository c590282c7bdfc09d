"""Conversions between the supported layouts: an EuRoC ASL folder as a ROS bag plus Kalibr files.

:func:`asl_to_rosbag` writes the folder's IMU and images (streamed, one frame at a time) into a
ROS1 ``.bag`` or a ROS2 bag folder through :func:`visfm_gtsam.io.rosbag.write_rosbag`, and its
calibration as ``camchain-imucam.yaml`` / ``imu.yaml`` next to it -- what a user recording with
ROS and calibrating with Kalibr holds.
"""

from __future__ import annotations

from pathlib import Path

from ._common import as_path
from .euroc import read_euroc
from .images import EurocImages
from .kalibr import write_kalibr_camchain, write_kalibr_imu
from .rosbag import write_rosbag

__all__ = ["asl_to_rosbag"]


def asl_to_rosbag(folder, bag, *, version: str = "ros1", storage: str = "sqlite3", compressed=False) -> dict:
    """Write an EuRoC ASL folder as a ROS bag plus Kalibr calibration files.

    bag: the ``.bag`` file (ROS1) or bag folder (ROS2) to create; the Kalibr files go into its
    parent folder as ``<bag stem>-camchain-imucam.yaml`` and ``<bag stem>-imu.yaml``.  Topics:
    ``/imu0`` and ``/cam<i>/image_raw``.  Returns {"bag", "camchain", "imu_yaml"} paths.
    """
    d = read_euroc(folder)
    bag = as_path(bag)
    bag.parent.mkdir(parents=True, exist_ok=True)
    topics = [f"/cam{i}/image_raw" for i in range(len(d.rig))]
    src = EurocImages(folder, cameras=d.camera_names, t0_ns=d.t0_ns)
    write_rosbag(bag, imu=d.imu, t0_abs=d.t0_abs, frames=iter(src), imu_topic="/imu0", image_topics=topics,
                 version=version, storage=storage, compressed=compressed)
    stem = bag.name[:-len(bag.suffix)] if bag.suffix else bag.name
    cam = write_kalibr_camchain(Path(bag.parent) / f"{stem}-camchain-imucam.yaml", d.rig, topics=topics)
    imu = write_kalibr_imu(Path(bag.parent) / f"{stem}-imu.yaml", d.imu_noise, topic="/imu0")
    return {"bag": bag, "camchain": cam, "imu_yaml": imu}
