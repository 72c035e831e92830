"""ROS messages of the simulator's topics, built with FLINT's shared converters.

Generic builders (images, camera info, poses, tf) come from :mod:`flint.io.ros_convert`; only
what is specific to the simulator (label images, odometry with twist, hazard, world metadata)
is assembled here. Topic names live in ``TOPICS`` so recorders and readers agree on them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from flint.core.types import CameraModel
from flint.io import ros_convert as rc
from flint.io.rosbag2_writer import BagWriter

CAMERA_FRAME = "camera_optical_frame"
BASE_FRAME = "base_link"
FOOTPRINT_FRAME = "base_footprint"
ODOM_FRAME = "odom"


@dataclass(frozen=True)
class Topics:
    """Topic names of a recording."""

    image: str = "/camera/image_raw"
    camera_info: str = "/camera/camera_info"
    odom: str = "/odom"
    cmd_vel: str = "/cmd_vel"
    semantic: str = "/gt/semantic"
    instance: str = "/gt/instance"
    traversable: str = "/gt/traversable"
    hazard: str = "/sim/hazard"
    world: str = "/sim/world"


TOPICS = Topics()


def label_image_msg(labels: np.ndarray, stamp_ns: int, frame_id: str, typestore: Any) -> Any:
    """A ``mono8`` (uint8) or ``mono16`` (uint16, little-endian) ``sensor_msgs/Image``."""
    labels = np.ascontiguousarray(labels)
    encodings = {np.dtype(np.uint8): "mono8", np.dtype(np.uint16): "mono16"}
    if labels.ndim != 2 or labels.dtype not in encodings:
        raise ValueError(
            f"label images are (H, W) uint8 or uint16, got {labels.dtype} {labels.shape}"
        )
    h, w = labels.shape
    return typestore.types["sensor_msgs/msg/Image"](
        header=rc.header(stamp_ns, frame_id, typestore),
        height=h,
        width=w,
        encoding=encodings[labels.dtype],
        is_bigendian=0,
        step=w * labels.itemsize,
        data=labels.astype(labels.dtype.newbyteorder("<"), copy=False).view(np.uint8).reshape(-1),
    )


def odometry_msg(
    T_odom_base: np.ndarray, linear: np.ndarray, angular: np.ndarray, stamp_ns: int, typestore: Any
) -> Any:
    """``nav_msgs/Odometry`` with pose and body-frame twist (ground truth: zero covariance)."""
    msg = rc.matrix_to_odometry(T_odom_base, stamp_ns, ODOM_FRAME, BASE_FRAME, typestore)
    vec = typestore.types["geometry_msgs/msg/Vector3"]
    msg.twist.twist.linear = vec(x=float(linear[0]), y=float(linear[1]), z=float(linear[2]))
    msg.twist.twist.angular = vec(x=float(angular[0]), y=float(angular[1]), z=float(angular[2]))
    return msg


def twist_msg(v: float, omega: float, typestore: Any) -> Any:
    """``geometry_msgs/Twist`` of a (v, ω) command, as a diff-drive controller takes it."""
    vec = typestore.types["geometry_msgs/msg/Vector3"]
    return typestore.types["geometry_msgs/msg/Twist"](
        linear=vec(x=float(v), y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=float(omega))
    )


class SimBag:
    """The simulator's view of a :class:`BagWriter`: one method per kind of sample."""

    def __init__(self, writer: BagWriter, compressed_rgb: bool = False) -> None:
        self.writer = writer
        self.ts = writer.typestore
        self.compressed_rgb = compressed_rgb

    def world(
        self, metadata: dict[str, Any], T_base_camera: np.ndarray | None, stamp_ns: int
    ) -> None:
        """Latched world metadata (JSON) and the static transforms: base_link -> base_footprint
        (the ground under base_link, ``ground_offset_m`` below it, as ROS robots publish it) and
        base_link -> camera."""
        text = json.dumps(metadata, sort_keys=True, default=str)
        msg = self.ts.types["std_msgs/msg/String"](data=text)
        self.writer.write(TOPICS.world, msg, stamp_ns, latched=True)
        T_base_footprint = np.eye(4)
        T_base_footprint[2, 3] = -float(metadata.get("ground_offset_m", 0.0))
        edges = [rc.Transform(BASE_FRAME, FOOTPRINT_FRAME, T_base_footprint)]
        if T_base_camera is not None:
            edges.append(rc.Transform(BASE_FRAME, CAMERA_FRAME, T_base_camera))
        self.writer.write_tf(edges, stamp_ns, static=True)

    def odometry(
        self, T: np.ndarray, linear: np.ndarray, angular: np.ndarray, hazard: int, stamp_ns: int
    ) -> None:
        self.writer.write(
            TOPICS.odom, odometry_msg(T, linear, angular, stamp_ns, self.ts), stamp_ns
        )
        self.writer.write_tf([rc.Transform(ODOM_FRAME, BASE_FRAME, T)], stamp_ns)
        self.writer.write(TOPICS.hazard, self.ts.types["std_msgs/msg/UInt8"](data=hazard), stamp_ns)

    def command(self, v: float, omega: float, stamp_ns: int) -> None:
        self.writer.write(TOPICS.cmd_vel, twist_msg(v, omega, self.ts), stamp_ns)

    def camera(
        self, rgb: np.ndarray, camera: CameraModel, gt: dict[str, np.ndarray], stamp_ns: int
    ) -> None:
        """Image, camera info and the ground-truth label images of one frame."""
        ts, w = self.ts, self.writer
        if self.compressed_rgb:
            w.write(
                TOPICS.image + "/compressed",
                rc.rgb_to_compressed_msg(rgb, stamp_ns, CAMERA_FRAME, ts),
                stamp_ns,
            )
        else:
            w.write(TOPICS.image, rc.rgb_to_image_msg(rgb, stamp_ns, CAMERA_FRAME, ts), stamp_ns)
        w.write(
            TOPICS.camera_info,
            rc.camera_model_to_camera_info(camera, stamp_ns, CAMERA_FRAME, ts),
            stamp_ns,
        )
        for name in ("semantic", "instance", "traversable"):
            msg = label_image_msg(gt[name], stamp_ns, CAMERA_FRAME, ts)
            w.write(getattr(TOPICS, name), msg, stamp_ns)
