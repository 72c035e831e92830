"""Pictures of a run: camera overlay beside the costmap, as PNG files every N frames.

The costmap panel marks the robot (a triangle pointing where it heads) and carries a scale bar;
a legend below the pictures names the colours (the overlay's and the costmap's are the same:
blue = traversable / free, orange = not traversable / lethal, grey = unknown).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from flint.core.errors import ConfigError
from flint.core.interfaces import CostmapSink
from flint.core.overlay import UNKNOWN_RGB, colour_of, costmap_image, head_overlay
from flint.core.types import Costmap, Estimate
from flint.io.outputs import check_writable, output_error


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


ROBOT_RGB = (255, 0, 255)
"""Colour of the robot marker on the costmap panel (no cost colour is magenta)."""
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def costmap_panel(costmap: Costmap, T_odom_base: np.ndarray | None, height: int) -> np.ndarray:
    """The costmap picture about ``height`` pixels tall, with the robot and a scale bar."""
    rows = costmap.data.shape[0]
    scale = max(1, round(height / rows))
    image = costmap_image(costmap.data, scale)
    px = scale / costmap.resolution  # pixels per metre
    ox, oy = costmap.origin_xyz[:2]
    x, y, yaw = 0.0, 0.0, 0.0
    if costmap.frame_id != "base_link" and T_odom_base is not None:
        x, y = float(T_odom_base[0, 3]), float(T_odom_base[1, 3])
        yaw = float(np.arctan2(T_odom_base[1, 0], T_odom_base[0, 0]))
    centre = np.array([(x - ox) * px, rows * scale - (y - oy) * px])
    size = max(4.0, 0.04 * rows * scale)
    ahead = np.array([np.cos(yaw), -np.sin(yaw)])  # image y points down
    side = np.array([-ahead[1], ahead[0]])
    tip = centre + size * ahead
    left, right = centre - size * (ahead - 0.6 * side), centre - size * (ahead + 0.6 * side)
    cv2.fillPoly(image, [np.rint([tip, left, right]).astype(np.int32)], ROBOT_RGB)
    _scale_bar(image, px)
    return image


def _scale_bar(image: np.ndarray, px_per_m: float) -> None:
    """A white bar of a round length (1, 2, 5, 10 … m) in the bottom-left corner, labelled."""
    h, w = image.shape[:2]
    metres = next((m for m in (1, 2, 5, 10, 20, 50) if m * px_per_m >= w / 8), 50)
    length = round(metres * px_per_m)
    x0, y0 = max(2, w // 40), h - max(4, h // 30)
    thick = max(1, h // 150)
    cv2.line(image, (x0, y0), (x0 + length, y0), (255, 255, 255), thick)
    font = max(0.3, h / 600)
    cv2.putText(image, f"{metres} m", (x0, y0 - 3 * thick), _FONT, font, (255, 255, 255), thick)


def legend(width: int) -> np.ndarray:
    """A strip ``width`` wide: the colour scale from not traversable to traversable (its ends
    named below it), then a grey swatch for unknown and the robot marker, each named."""
    h = max(30, width // 16)
    strip = np.full((h, width, 3), 255, np.uint8)
    swatch, pad = h // 3, max(4, width // 60)
    bar_w = width // 2 - 2 * pad
    words = ("not traversable", "traversable", "unknown", "robot")
    font = _fitting_font(words, width - bar_w - 4 * swatch - 8 * pad, h / 90)
    ramp = np.linspace(0.0, 1.0, bar_w, dtype=np.float32)[None].repeat(swatch, 0)
    strip[pad : pad + swatch, pad : pad + bar_w] = colour_of(ramp)
    baseline, black = h - pad // 2, (0, 0, 0)
    cv2.putText(strip, words[0], (pad, baseline), _FONT, font, black, 1)
    right = _text_width(words[1], font)
    cv2.putText(strip, words[1], (pad + bar_w - right, baseline), _FONT, font, black, 1)
    x = 3 * pad + bar_w
    strip[pad : pad + swatch, x : x + swatch] = UNKNOWN_RGB
    cv2.putText(strip, words[2], (x + swatch + pad, pad + swatch), _FONT, font, black, 1)
    x += swatch + 2 * pad + _text_width(words[2], font)
    marker = np.array([[x, pad + swatch], [x + swatch // 2, pad], [x + swatch, pad + swatch]])
    cv2.fillPoly(strip, [marker], ROBOT_RGB)
    cv2.putText(strip, words[3], (x + swatch + pad, pad + swatch), _FONT, font, black, 1)
    return strip


def _text_width(text: str, font: float) -> int:
    return int(cv2.getTextSize(text, _FONT, font, 1)[0][0])


def _fitting_font(words: tuple[str, ...], room: int, largest: float) -> float:
    """The largest font scale (down to 0.25) at which the two ramp labels fit under half the
    strip and the other two beside the swatches."""
    font = max(0.25, largest)
    while font > 0.25 and (
        _text_width(words[0], font) + _text_width(words[1], font) > 2 * room
        or _text_width(words[2], font) + _text_width(words[3], font) > room
    ):
        font -= 0.05
    return font


def picture(overlay: np.ndarray, costmap: Costmap, T_odom_base: np.ndarray | None) -> np.ndarray:
    """Overlay | costmap panel, over a legend."""
    top = side_by_side(overlay, costmap_panel(costmap, T_odom_base, overlay.shape[0]))
    return np.concatenate([top, legend(top.shape[1])], axis=0)


@dataclass
class PngSinkConfig:
    path: str
    """Folder for the PNG files (created at the first picture)."""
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
        """Check the folder can be made; it is created at the first picture."""
        self.preflight()
        self._count = 0

    def preflight(self) -> None:
        check_writable(self.config.path, f"sink.{self.name}.path")

    def write(self, estimate: Estimate) -> None:
        self._count += 1
        if (self._count - 1) % max(1, self.config.every):
            return
        for head, costmap in estimate.costmaps.items():
            overlay = head_overlay(estimate, head)
            assert overlay is not None  # every costmap's head has probabilities
            pic = picture(overlay, costmap, estimate.frame.T_odom_base)
            path = Path(self.config.path) / f"{head}_{estimate.frame.stamp_ns}.png"
            write_png(path, pic)
            self.written.append(path)


def write_png(path: Path, rgb: np.ndarray) -> Path:
    """Encode and write one (H, W, 3) RGB picture (folders made); a refused write is an
    OutputError naming the file."""
    ok, data = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok, "OpenCV encodes any uint8 RGB image as PNG"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data.tobytes())
    except OSError as exc:
        raise output_error(path, exc) from exc
    return path
