"""Recording estimates into a rosbag2 (MCAP) directory that ``ros2 bag`` and Foxglove open.

Per frame: each head's costmap as a ``nav_msgs/OccupancyGrid``, the first head's traversability
overlay as an ``rgb8`` image, and the robot pose on /tf; the camera mount goes on /tf_static once
per camera frame, so the costmap and the image display in place.

The costmap topics are recorded with the QoS the live sinks offer (reliable, transient local,
depth 1) in ``offered_qos_profiles``, as ``ros2 bag record`` would, so ``ros2 bag play``
republishes them latched and Nav2's StaticLayer receives them. Run beside a live sink
(``sink=[dds,mcap]``), the bag also holds the all-unknown grids the live sink published
(:func:`record_live_sinks`), so it replays what the wire carried.

The bag is created at the first message: a run that fails before its first frame leaves
nothing behind, but :meth:`Rosbag2Sink.open` checks the path first, so a run that could not
write its bag fails before it reads anything.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flint.core.errors import ConfigError
from flint.core.interfaces import CostmapSink
from flint.core.overlay import (
    camera_image,
    head_overlay,
    label_probabilities,
    traversability_overlay,
)
from flint.core.types import Costmap, Estimate
from flint.io import ros_convert as rc
from flint.io.live_sink import LiveCostmapSink, head_topics
from flint.io.outputs import check_writable
from flint.io.rosbag2_writer import BagWriter, BagWriterError, looks_like_bag


@dataclass
class Rosbag2SinkConfig:
    path: str
    """Output rosbag2 directory (metadata.yaml + .mcap); it must not exist unless overwrite."""
    costmap_topic: str = "/flint/costmap"
    """OccupancyGrid topic of the first head; further heads go on <costmap_topic>/<head>."""
    overlay_topic: str = "/flint/traversability"
    """Image topic of the first head's traversability painted over the camera image."""
    overlay_every: int = 1
    """Write the overlay image every n-th frame (0 = never): it is most of the sink's cost."""
    overlay_width: int = 640
    """Width in pixels of the overlay and label images (aspect kept, never enlarged; 0 = the
    camera's): a 1280x720 rgb8 image is 2.7 MB a frame to copy and store, 640 wide a quarter."""
    labels_topic: str = "/flint/labels"
    """Image topics <labels_topic>/<strategy> of label strategies previewed on the stream."""
    overwrite: bool = False
    """Replace an existing bag at path."""
    odom_frame: str = "odom"
    """Parent frame of the robot pose written on /tf."""
    base_frame: str = "base_link"
    """Robot body frame: child of odom_frame on /tf, parent of the camera on /tf_static."""

    def __post_init__(self) -> None:
        if self.overlay_every < 0 or self.overlay_width < 0:
            raise ConfigError(
                f"mcap sink: overlay_every and overlay_width must be >= 0 (0 = never / the "
                f"camera's width), got {self.overlay_every} and {self.overlay_width}"
            )


class Rosbag2Sink(CostmapSink):
    """Writes costmaps, overlays and tf of every estimate to a rosbag2 MCAP directory."""

    name = "mcap"

    Config = Rosbag2SinkConfig

    def __init__(self, config: Any = None) -> None:
        super().__init__(config)
        self._writer: BagWriter | None = None
        self._opened = False
        self._lock = threading.Lock()
        self._static_frames: set[str] = set()
        self._count = 0

    def open(self) -> None:
        """Check the output path (ConfigError naming the option to change); the bag itself is
        created at the first message."""
        self._check_path()
        self._opened = True
        self._static_frames.clear()
        self._count = 0

    def preflight(self) -> None:
        self._check_path()

    def _check_path(self) -> None:
        cfg, key = self.config, f"sink.{self.name}"
        path = Path(cfg.path)
        if path.exists() and not cfg.overwrite:
            raise ConfigError(
                f"output {path} already exists; pass {key}.overwrite=true to replace it, or "
                "another out= folder"
            )
        if path.exists() and not looks_like_bag(path):
            raise ConfigError(f"refusing to overwrite {path}: it does not look like a bag")
        check_writable(path, f"{key}.path", folder=False)

    def _bag(self) -> BagWriter:
        """The open bag writer, created on the first message."""
        if self._writer is None:
            if not self._opened:
                raise BagWriterError(
                    "Rosbag2Sink.write called before open(); use it as a context manager"
                )
            cfg = self.config
            self._writer = BagWriter(cfg.path, "rosbag2-mcap", overwrite=cfg.overwrite).open()
        return self._writer

    def write(self, estimate: Estimate) -> None:
        """Write one estimate's costmaps, overlay and tf, all stamped with the frame's stamp."""
        with self._lock:
            self._write(self._bag(), estimate)

    def record_grid(self, topic: str, costmap: Costmap) -> None:
        """Record a grid a live sink published on ``topic`` (an all-unknown one), latched."""
        with self._lock:
            writer = self._bag()
            grid = rc.costmap_to_occupancy_grid(costmap, writer.typestore)
            writer.write(topic, grid, costmap.stamp_ns, latched=True)

    def _write(self, writer: BagWriter, estimate: Estimate) -> None:
        frame = estimate.frame
        self._write_tf(writer, estimate)
        for head, topic in head_topics(self.config.costmap_topic, list(estimate.costmaps)).items():
            costmap = estimate.costmaps[head]
            grid = rc.costmap_to_occupancy_grid(costmap, writer.typestore)
            writer.write(topic, grid, costmap.stamp_ns, latched=True)
        self._count += 1
        every = self.config.overlay_every
        due = every > 0 and (self._count - 1) % every == 0
        overlay = head_overlay(estimate, width=self.config.overlay_width) if due else None
        if overlay is not None:
            image = rc.rgb_to_image_msg(overlay, frame.stamp_ns, frame.frame_id, writer.typestore)
            writer.write(self.config.overlay_topic, image, frame.stamp_ns)
        for strategy, labels in estimate.labels.items():
            image = camera_image(estimate, self.config.overlay_width)
            painted = traversability_overlay(image, label_probabilities(labels.labels))
            image = rc.rgb_to_image_msg(painted, frame.stamp_ns, frame.frame_id, writer.typestore)
            writer.write(f"{self.config.labels_topic}/{strategy}", image, frame.stamp_ns)

    def _write_tf(self, writer: BagWriter, estimate: Estimate) -> None:
        frame, cfg = estimate.frame, self.config
        if frame.frame_id not in self._static_frames:
            mount = rc.Transform(cfg.base_frame, frame.frame_id, frame.T_base_camera)
            writer.write_tf([mount], frame.stamp_ns, static=True)
            self._static_frames.add(frame.frame_id)
        if frame.T_odom_base is not None:
            pose = rc.Transform(cfg.odom_frame, cfg.base_frame, frame.T_odom_base)
            writer.write_tf([pose], frame.stamp_ns)

    def close(self) -> None:
        """Finish the bag: summary, footer and metadata.yaml."""
        with self._lock:
            writer, self._writer = self._writer, None
            self._opened = False
        if writer is not None:
            writer.close()


def record_live_sinks(sinks: Sequence[CostmapSink]) -> list[CostmapSink]:
    """Have every bag sink record the unknown grids of every live sink of the same run, and
    return the sinks in the order to open them: bag sinks first, so their output is checked
    before a live sink connects, and closed last (the pipeline closes in reverse), after a live
    sink's closing unknown grid went into them."""
    bags = [s for s in sinks if isinstance(s, Rosbag2Sink)]
    for live in (s for s in sinks if isinstance(s, LiveCostmapSink)):
        for bag in bags:
            live.on_unknown(bag.record_grid)
    return sorted(sinks, key=lambda s: not isinstance(s, Rosbag2Sink))
