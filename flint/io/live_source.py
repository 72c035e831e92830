"""Frames from live ROS 2 topics, shared by the rclpy and the plain-DDS sources.

A transport hands decoded rosbags-style messages (same field names under rclpy) to
:class:`LiveRosSource`: camera info and tf are kept, each image becomes a :class:`Frame` with the
latest calibration, the camera mount (configured, or looked up on tf) and the robot pose in
``odom_frame`` at the image stamp, and is offered to the one-slot buffer of
:class:`~flint.core.realtime.LiveFrameSource`, which keeps only the newest. An image that cannot
be used is skipped and counted by reason, never fatal.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter, deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

import numpy as np

from flint.core.errors import ConfigError, FrameError, SourceError
from flint.core.realtime import LiveFrameSource
from flint.core.types import CameraModel, Frame
from flint.io import ros_convert as rc
from flint.io.ros_topics import (
    CAMERA_INFO_TYPE,
    COMPRESSED_TYPE,
    IMAGE_TYPE,
    SENSOR,
    TF,
    TF_STATIC,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    TF_TYPE,
    QosSpec,
)
from flint.io.tf_tree import NoTfPath, TfTree

log = logging.getLogger(__name__)
_R = TypeVar("_R")


@dataclass
class LiveSourceConfig:
    """Options every live ROS 2 source has."""

    image_topic: str = "/camera/image_raw"
    """Camera image topic: sensor_msgs/Image, or CompressedImage when compressed is true."""
    compressed: bool = False
    """image_topic carries sensor_msgs/CompressedImage (jpeg or png) instead of raw Image."""
    camera_info_topic: str = "/camera/camera_info"
    """sensor_msgs/CameraInfo topic of that camera (calibrated)."""
    base_frame: str = "base_link"
    """Robot body frame: the camera mount is looked up from here to the image's frame_id."""
    odom_frame: str = "odom"
    """Fixed frame of the robot pose, looked up on /tf; "" leaves the pose unknown (base_link grids)."""
    camera_mount: list[float] = field(default_factory=list)
    """T_base_camera of the image's optical frame as [x, y, z, roll, pitch, yaw] (m, rad; ROS
    fixed-axis RPY) in base_frame; [] looks the mount up on /tf_static and /tf."""
    tf_tolerance_s: float = 0.1
    """Largest gap between an image stamp and the tf samples used for it."""
    idle_timeout_s: float = 0.0
    """End the stream when no image arrived for this long (0 = run until stopped)."""


def rpy_to_matrix(xyz_rpy: list[float]) -> np.ndarray:
    """4x4 transform of [x, y, z, roll, pitch, yaw]: R = Rz(yaw) Ry(pitch) Rx(roll), as ROS."""
    if len(xyz_rpy) != 6 or not np.all(np.isfinite(xyz_rpy)):
        raise ConfigError(
            f"camera_mount must be 6 finite numbers [x, y, z, roll, pitch, yaw], got {xyz_rpy}"
        )
    x, y, z, roll, pitch, yaw = (float(v) for v in xyz_rpy)
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    T = np.eye(4)
    T[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    T[:3, 3] = (x, y, z)
    return T


class LiveTf:
    """tf as it arrives: the newest static edges and the recent samples of each moving edge."""

    def __init__(self, history: int = 400) -> None:
        self._lock = threading.Lock()
        self._static: dict[str, rc.Transform] = {}
        self._moving: dict[str, deque[tuple[int, rc.Transform]]] = {}
        self._history = history

    def add(self, msg: Any, static: bool) -> None:
        """Add every edge of a ``tf2_msgs/TFMessage``."""
        edges = rc.tf_message_transforms(msg)
        with self._lock:
            for stamp, edge in edges:
                if static:
                    self._static[edge.child_frame] = edge
                else:
                    samples = self._moving.setdefault(edge.child_frame, deque(maxlen=self._history))
                    samples.append((stamp, edge))

    def snapshot(self) -> TfTree:
        """A tf tree of what arrived so far, for lookups at any recent stamp."""
        tree = TfTree()
        with self._lock:
            for edge in self._static.values():
                tree.add(0, edge, static=True)
            for samples in self._moving.values():
                for stamp, edge in samples:
                    tree.add(stamp, edge, static=False)
        tree.finish()
        return tree


class LiveRosSource(LiveFrameSource):
    """Base of the live sources; a transport subscribes (``start``) and calls the ``on_*`` methods."""

    Config: ClassVar[type] = LiveSourceConfig

    def __init__(self, config: Any = None) -> None:
        super().__init__(config)
        cfg = self.config
        if cfg.tf_tolerance_s < 0 or cfg.idle_timeout_s < 0:
            raise ConfigError(
                "source.tf_tolerance_s and source.idle_timeout_s must not be negative"
            )
        self.idle_timeout_s = float(cfg.idle_timeout_s)
        self.mount = rpy_to_matrix(list(cfg.camera_mount)) if cfg.camera_mount else None
        self.tf = LiveTf()
        self._camera: CameraModel | None = None
        self._tol_ns = round(cfg.tf_tolerance_s * 1e9)
        self._seq = 0
        self._logged: set[str] = set()
        self._failure: BaseException | None = None
        self.received: Counter[str] = Counter()
        """Messages received per subscribed topic (for :meth:`waiting_for`)."""

    def frames(self) -> Iterator[Frame]:
        """The newest frame whenever asked; raises SourceError if the receive thread died."""
        yield from super().frames()
        if self._failure is not None:
            raise SourceError(
                f"source={self.name} stopped receiving: {self._failure!r}"
            ) from self._failure

    def receive_failed(self, exc: BaseException) -> None:
        """A transport's receive thread died: end the stream, which then raises."""
        self._failure = exc
        self.slot.close()

    def subscriptions(self) -> dict[str, tuple[str, QosSpec]]:
        """Topic → (message type, QoS) the transport subscribes to."""
        cfg = self.config
        subs = {
            cfg.image_topic: (COMPRESSED_TYPE if cfg.compressed else IMAGE_TYPE, SENSOR),
            cfg.camera_info_topic: (CAMERA_INFO_TYPE, SENSOR),
        }
        if cfg.odom_frame or self.mount is None:
            subs[TF_TOPIC] = (TF_TYPE, TF)
            subs[TF_STATIC_TOPIC] = (TF_TYPE, TF_STATIC)
        return subs

    def waiting_for(self) -> str:
        cfg = self.config
        counts = ", ".join(f"{t} {self.received[t]}" for t in self.subscriptions())
        hints = []
        if not self.received[cfg.image_topic]:
            hints.append(
                f"nothing arrived on {cfg.image_topic}: is the camera publishing there (ros2 topic "
                "list), in this ROS domain, as "
                + ("sensor_msgs/CompressedImage" if cfg.compressed else "sensor_msgs/Image")
                + " (source.compressed)?"
            )
        elif not self.received[cfg.camera_info_topic]:
            hints.append(
                f"images arrive but no camera info on {cfg.camera_info_topic}: "
                "set source.camera_info_topic"
            )
        elif self.stats.skipped:
            hints.append(f"every image was skipped: {dict(self.stats.skipped)}")
        return f"messages received: {counts}" + "".join(f"; {h}" for h in hints)

    def on_message(self, topic: str, msg: Any) -> None:
        """Route one decoded message of a subscribed topic."""
        self.received[topic] += 1
        cfg = self.config
        if topic == cfg.image_topic:
            self.on_image(msg)
        elif topic == cfg.camera_info_topic:
            self.on_camera_info(msg)
        elif topic in (TF_TOPIC, TF_STATIC_TOPIC):
            self._guard("bad tf", lambda: self.tf.add(msg, static=topic == TF_STATIC_TOPIC))

    def on_camera_info(self, msg: Any) -> None:
        def keep() -> None:
            self._camera = rc.camera_info_to_model(msg)

        self._guard("bad camera_info", keep)

    def on_image(self, msg: Any) -> None:
        frame = self._guard("bad image", lambda: self.frame_of(msg))
        if frame is not None:
            self.offer(frame)

    def frame_of(self, msg: Any) -> Frame | None:
        """The frame of one image message, or None (skipped and counted) when it cannot be placed."""
        if self._camera is None:
            self._skip("no camera_info yet", self.config.camera_info_topic)
            return None
        decode = rc.compressed_to_rgb if self.config.compressed else rc.image_to_rgb
        stamp = rc.stamp_to_ns(msg.header.stamp)
        camera_frame = str(msg.header.frame_id).lstrip("/") or "camera"
        poses = self._poses(camera_frame, stamp)
        if poses is None:
            return None
        self._seq += 1
        T_base_camera, T_odom_base = poses
        return Frame(
            stamp, decode(msg), self._camera, T_base_camera, T_odom_base, camera_frame, self._seq
        )

    def _poses(self, camera_frame: str, stamp: int) -> tuple[np.ndarray, np.ndarray | None] | None:
        cfg = self.config
        tree = self.tf.snapshot()
        try:
            mount = self.mount
            if mount is None:
                mount = tree.lookup(cfg.base_frame, camera_frame, stamp, self._tol_ns)
            pose = None
            if cfg.odom_frame:
                pose = tree.lookup(cfg.odom_frame, cfg.base_frame, stamp, self._tol_ns)
        except NoTfPath as exc:
            self._skip("no tf path", str(exc))
            return None
        return mount, pose

    def _guard(self, reason: str, work: Callable[[], _R]) -> _R | None:
        """``work()``, or None when it raised a FrameError (skipped and counted under reason)."""
        try:
            return work()
        except FrameError as exc:
            self._skip(getattr(exc, "reason", reason), str(exc))
            return None

    def _skip(self, reason: str, detail: str) -> None:
        self.stats.skip(reason)
        if reason not in self._logged:
            self._logged.add(reason)
            log.warning(
                "skipping live frames: %s (%s); further ones are only counted", reason, detail
            )
