"""Pictures of a run: camera overlay beside the costmap, as PNG files every N frames."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from flint.core.errors import ConfigError
from flint.core.interfaces import CostmapSink
from flint.core.overlay import costmap_image, head_overlay
from flint.core.types import Estimate


def side_by_side(left: np.ndarray, right: np.ndarray, gap: int = 8) -> np.ndarray:
    """Two RGB images on one canvas, the right one scaled to the left one's height."""
    h = left.shape[0]
    scale = h / right.shape[0]
    right = cv2.resize(
        right, (max(1, round(right.shape[1] * scale)), h), interpolation=cv2.INTER_NEAREST
    )
    canvas = np.full((h, left.shape[1] + gap + right.shape[1], 3), 255, np.uint8)
    canvas[:, : left.shape[1]] = left
    canvas[:, left.shape[1] + gap :] = right
    return canvas


@dataclass
class PngSinkConfig:
    path: str
    """Folder for the PNG files (created)."""
    every: int = 10
    """Write one picture every this many frames (1 = every frame)."""

    def __post_init__(self) -> None:
        if self.every < 1:
            raise ConfigError(f"png sink: every must be >= 1, got {self.every}")


class PngSink(CostmapSink):
    """Writes ``<path>/<head>_<stamp>.png``: the traversability overlay and the costmap."""

    name = "png"

    Config = PngSinkConfig

    def __init__(self, config: PngSinkConfig | None = None) -> None:
        super().__init__(config)
        self._count = 0
        self.written: list[Path] = []

    def open(self) -> None:
        Path(self.config.path).mkdir(parents=True, exist_ok=True)
        self._count = 0

    def write(self, estimate: Estimate) -> None:
        self._count += 1
        if (self._count - 1) % max(1, self.config.every):
            return
        for head, costmap in estimate.costmaps.items():
            overlay = head_overlay(estimate, head)
            assert overlay is not None  # every costmap's head has probabilities
            picture = side_by_side(overlay, costmap_image(costmap.data))
            path = Path(self.config.path) / f"{head}_{estimate.frame.stamp_ns}.png"
            cv2.imwrite(str(path), cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
            self.written.append(path)
