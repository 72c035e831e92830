"""Traversability overlays: per-patch probabilities painted over the camera image.

A diverging colour scale (orange = low traversability, near-white = uncertain, blue = high) is
alpha-blended over the image, so a viewer sees both the scene and the estimate. Patches without
an estimate (NaN) leave the image untouched rather than pretending to know.
"""

from __future__ import annotations

import cv2
import numpy as np

from flint.core.errors import FrameError
from flint.core.types import Estimate

#: Colour stops (RGB) at probability 0, 0.5 and 1.
_STOPS = np.array([[245, 120, 20], [240, 240, 240], [30, 100, 230]], dtype=np.float32)


def _colour_table() -> np.ndarray:
    """(256, 1, 3) uint8 RGB colour of each quantised probability: a user colour map of
    ``cv2.applyColorMap`` (one channel in, three out: 2-3x faster than a 3-channel ``cv2.LUT``
    of the index merged three times, the same pixels)."""
    p = np.linspace(0.0, 1.0, 256)
    table = np.stack([np.interp(p, [0.0, 0.5, 1.0], _STOPS[:, c]) for c in range(3)], axis=1)
    return np.ascontiguousarray(np.rint(table).astype(np.uint8)[:, None])


_TABLE = _colour_table()


def colour_of(probabilities: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB of (H, W) probabilities in [0, 1] (legends use it too)."""
    return _colour(np.asarray(probabilities, dtype=np.float32))


def _colour(probabilities: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB of (H, W) probabilities in [0, 1]."""
    return cv2.applyColorMap(cv2.convertScaleAbs(probabilities, alpha=255.0), _TABLE)


def _upsample(probabilities: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear upsampling to (H, W) that ignores NaN patches instead of spreading them.

    Values and the validity mask are resized separately and renormalised; returns the values in
    [0, 1] and the (H, W) mask of pixels mostly covered by known patches.
    """
    size = (width, height)
    valid = np.isfinite(probabilities)
    num = cv2.resize(np.where(valid, probabilities, 0.0).astype(np.float32), size)
    den = cv2.resize(valid.astype(np.float32), size)
    known = den >= 0.5
    return np.clip(num / np.maximum(den, 1e-6), 0.0, 1.0), known


def traversability_overlay(
    image_rgb: np.ndarray, probabilities: np.ndarray, alpha: float = 0.5
) -> np.ndarray:
    """Blend per-patch traversability ``(h, w)`` in [0, 1] over an ``(H, W, 3)`` uint8 image.

    Returns a new ``(H, W, 3)`` uint8 image; NaN patches keep the original pixels.
    """
    image = np.ascontiguousarray(image_rgb)
    probs = np.asarray(probabilities, dtype=np.float32)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise FrameError(f"overlay needs an (H, W, 3) uint8 image, got {image.dtype} {image.shape}")
    if probs.ndim != 2 or probs.size == 0:
        raise FrameError(f"overlay needs (h, w) patch probabilities, got shape {probs.shape}")
    height, width = image.shape[:2]
    if np.isfinite(probs).all():
        # Quantise at patch resolution and upsample the one-channel uint8 index (not a float
        # image), then colour it: the colour of the interpolated probability, to half a level.
        index = cv2.convertScaleAbs(np.clip(probs, 0.0, 1.0), alpha=255.0)
        dense_index = cv2.resize(index, (width, height), interpolation=cv2.INTER_LINEAR)
        colour = cv2.applyColorMap(dense_index, _TABLE)
        return cv2.addWeighted(image, 1.0 - alpha, colour, alpha, 0.0)
    dense, known = _upsample(probs, width, height)
    out = cv2.addWeighted(image, 1.0 - alpha, _colour(dense), alpha, 0.0)
    np.copyto(out, image, where=~known[..., None])
    return out


#: Colour of unknown (-1) costmap cells.
UNKNOWN_RGB = np.array([70, 70, 70], dtype=np.uint8)


def costmap_image(data: np.ndarray, scale: int = 4) -> np.ndarray:
    """Top-down RGB picture of an OccupancyGrid ``(rows, cols)`` int8 grid (y up, x right).

    Same colours as the overlay: blue = free (cost 0), orange = lethal (100), grey = unknown.
    """
    grid = np.asarray(data)
    if grid.ndim != 2:
        raise ValueError(f"costmap data must be 2-D, got shape {grid.shape}")
    rgb = _colour((100 - np.clip(grid, 0, 100)).astype(np.float32) / 100.0)
    rgb[grid < 0] = UNKNOWN_RGB
    rgb = np.ascontiguousarray(rgb[::-1])  # row 0 is the lowest y: put it at the bottom
    return cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)


def label_probabilities(labels: np.ndarray) -> np.ndarray:
    """Patch labels (1 / 0 / -1 abstain) as overlay probabilities (1.0 / 0.0 / NaN)."""
    out = np.where(labels == 1, 1.0, 0.0).astype(np.float32)
    out[labels < 0] = np.nan
    return out


def head_overlay(estimate: Estimate, head: str | None = None, width: int = 0) -> np.ndarray | None:
    """``head``'s (default: the first head's) overlay of the frame, painted once per estimate.

    ``width`` > 0 paints it on the camera image scaled to that width (aspect kept; never
    enlarged), which is cheaper to paint, copy and store; 0 = full resolution. Several sinks show
    the same picture (bag, DDS, ROS 2, PNG); the first one to ask pays for it. None when the
    estimate has no such head.
    """
    heads = list(estimate.costmaps) or list(estimate.probabilities)
    head = head if head is not None else (heads[0] if heads else None)
    if head is None or head not in estimate.probabilities:
        return None
    image = camera_image(estimate, width)
    key = (head, width if image is not estimate.frame.image else 0)
    if key not in estimate.overlays:
        probs = np.asarray(estimate.probabilities[head])
        estimate.overlays[key] = traversability_overlay(image, probs)
    return estimate.overlays[key]


def camera_image(estimate: Estimate, width: int = 0) -> np.ndarray:
    """The estimate's camera image scaled to ``width`` pixels (aspect kept) if that is smaller,
    else the image itself; scaled once per estimate and width, for every overlay at that width."""
    image = estimate.frame.image
    if not 0 < width < image.shape[1]:
        return image
    if width not in estimate.scaled_images:
        height = max(1, round(image.shape[0] * width / image.shape[1]))
        scaled = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
        estimate.scaled_images[width] = scaled
    return estimate.scaled_images[width]
