"""Recording estimates into a rosbag2 (MCAP) directory that ``ros2 bag`` and Foxglove open.

Per frame: each head's costmap as a ``nav_msgs/OccupancyGrid``, the first head's traversability
overlay as an ``rgb8`` image, and the robot pose on /tf; the camera mount goes on /tf_static once
per camera frame, so the costmap and the image display in place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from flint.core.errors import ConfigError
from flint.core.interfaces import CostmapSink
from flint.core.overlay import (
    camera_image,
    head_overlay,
    label_probabilities,
    traversability_overlay,
)
from flint.core.types import Estimate
from flint.io import ros_convert as rc
from flint.io.live_sink import head_topics
from flint.io.rosbag2_writer import BagWriter, BagWriterError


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
        self._static_frames: set[str] = set()
        self._count = 0

    def open(self) -> None:
        """Create the output bag (ConfigError when it exists and overwrite is off)."""
        cfg = self.config
        self._writer = BagWriter(cfg.path, "rosbag2-mcap", overwrite=cfg.overwrite).open()
        self._static_frames.clear()
        self._count = 0

    def write(self, estimate: Estimate) -> None:
        """Write one estimate's costmaps, overlay and tf, all stamped with the frame's stamp."""
        writer = self._writer
        if writer is None:
            raise BagWriterError(
                "Rosbag2Sink.write called before open(); use it as a context manager"
            )
        frame = estimate.frame
        self._write_tf(writer, estimate)
        for head, topic in head_topics(self.config.costmap_topic, list(estimate.costmaps)).items():
            costmap = estimate.costmaps[head]
            grid = rc.costmap_to_occupancy_grid(costmap, writer.typestore)
            writer.write(topic, grid, costmap.stamp_ns)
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
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()
