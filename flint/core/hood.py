"""The vehicle's own hood (bumper, bonnet) in a camera image, fitted from a run's frames.

A camera bolted to a robot sees its own front in the same pixels in every frame, while the
ground under and ahead of it streams past. Pixels whose colour barely changes between frames
taken a second apart while the robot moves, connected to the bottom edge of the image and below
the horizon, are the hood. A camera that does not see the robot gets an empty mask.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np


def fit_hood_mask(
    pairs: Sequence[tuple[np.ndarray, np.ndarray]],
    below_horizon: np.ndarray | None = None,
    *,
    max_change: float = 5.0,
    min_area: float = 0.002,
) -> np.ndarray:
    """(H, W) bool hood mask from pairs of ``(H, W, 3)`` uint8 frames of one run, each pair
    taken about a second apart while the robot moved (so the ground under any pixel changed).

    A pixel is static when the median over the pairs of its largest (slightly blurred) channel
    change is at most ``max_change`` grey levels: sensor noise and slow shading changes pass,
    ground that streamed past does not. Static regions touching the image's bottom edge with at
    least ``min_area`` of the image, holes filled, are the hood; ``below_horizon`` (H, W) bool,
    if given, limits it to the ground half of the image.
    """
    if len(pairs) < 3:
        return np.zeros(pairs[0][0].shape[:2] if pairs else (0, 0), bool)
    blur = lambda img: cv2.GaussianBlur(img, (5, 5), 0).astype(np.int16)  # noqa: E731
    change = np.stack([np.abs(blur(b) - blur(a)).max(axis=2) for a, b in pairs])
    static = (np.median(change, axis=0) <= max_change).astype(np.uint8)
    if below_horizon is not None:
        static &= below_horizon.astype(np.uint8)
    opened = cv2.morphologyEx(static, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    count, comp, stats, _ = cv2.connectedComponentsWithStats(opened, connectivity=8)
    h, w = opened.shape
    hood = np.zeros((h, w), bool)
    for k in range(1, count):
        y, ch, area = stats[k][1], stats[k][3], stats[k][4]
        if y + ch >= h and area >= min_area * h * w:
            hood |= comp == k
    return _fill_holes(hood)


def _fill_holes(mask: np.ndarray) -> np.ndarray:
    if not mask.any():
        return mask
    inv = (~mask).astype(np.uint8)
    count, comp, stats, _ = cv2.connectedComponentsWithStats(inv, connectivity=4)
    h, w = mask.shape
    out = mask.copy()
    for k in range(1, count):
        x, y, cw, ch, _ = stats[k]
        if x > 0 and y > 0 and x + cw < w and y + ch < h:  # a hole, not the outside
            out |= comp == k
    return out
