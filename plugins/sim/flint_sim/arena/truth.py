"""The world's ground truth as a map: where the Husky may drive, and the perfect costmap.

One boolean raster at the material map's resolution: traversable ground material (the
ontology's ``traversable``) with every obstacle's footprint disc removed. It decides
interventions (the footprint on non-drivable ground), checks routes, and fills the
``ground_truth`` head's costmaps.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from flint.core.ipm import UNKNOWN
from flint.core.types import Costmap
from flint_sim.obstacles import Obstacle
from flint_sim.ontology import CLASSES, TRAVERSABLE, lut
from flint_sim.terrain import Layout

_TRAVERSABLE = lut("traversable") == TRAVERSABLE
_COLOURS = lut("colour", np.float64) / 255.0
OBSTACLE = "obstacle"
MARGIN_M = 8.0
MAX_PX = 900


class WorldTruth:
    """Traversability of every point of one world (material and obstacles)."""

    def __init__(self, layout: Layout, obstacles: Sequence[Obstacle]) -> None:
        self.layout, self.size_m = layout, layout.size_m
        self.obstacle_mask = np.zeros(layout.material.shape, dtype=np.uint8)
        for o in obstacles:
            iy, ix = layout.texel_index(np.asarray(o.xy))
            r = max(int(np.ceil(o.radius / layout.texel_m)), 1)
            cv2.circle(self.obstacle_mask, (int(ix), int(iy)), r, 1, thickness=-1)
        self.raster = _TRAVERSABLE[layout.material] & (self.obstacle_mask == 0)
        """(M, M) bool: drivable texels (rows along y, columns along x)."""
        self._drivable: dict[int, np.ndarray] = {}

    def cells_of(self, xy: np.ndarray) -> list[tuple[int, int]]:
        iy, ix = self.layout.texel_index(np.atleast_2d(xy))
        return [(int(r), int(c)) for r, c in zip(iy, ix, strict=True)]

    def traversable(self, xy: np.ndarray) -> np.ndarray:
        """Whether points ``(…, 2)`` are drivable ground."""
        iy, ix = self.layout.texel_index(np.asarray(xy, dtype=np.float64))
        return self.raster[iy, ix]

    def what(self, xy: np.ndarray) -> str:
        """What is at one point: ``obstacle`` or the ground material's name."""
        iy, ix = self.layout.texel_index(np.asarray(xy, dtype=np.float64))
        if self.obstacle_mask[iy, ix]:
            return OBSTACLE
        return CLASSES[int(self.layout.material[iy, ix])].name

    def drivable(self, half_width_m: float) -> np.ndarray:
        """The raster eroded by ``half_width_m``: where the robot's centre may be (cached)."""
        r = max(int(np.ceil(half_width_m / self.layout.texel_m)), 1)
        if r not in self._drivable:
            kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
            self._drivable[r] = cv2.erode(self.raster.astype(np.uint8), kernel).astype(bool)
        return self._drivable[r]

    def costmap_like(self, seen: Costmap) -> Costmap:
        """The perfect costmap over the cells ``seen`` knows: 0 drivable, 100 not."""
        rows, cols = seen.data.shape
        res = seen.resolution
        x = seen.origin_xyz[0] + (np.arange(cols) + 0.5) * res
        y = seen.origin_xyz[1] + (np.arange(rows) + 0.5) * res
        xx, yy = np.meshgrid(x, y)
        free = self.traversable(np.stack([xx, yy], axis=-1))
        data = np.where(free, 0, 100).astype(np.int8)
        data[seen.data == UNKNOWN] = UNKNOWN
        return Costmap(data, res, seen.origin_xyz, 0.0, seen.frame_id, seen.stamp_ns)

    def top_down(self, xy: np.ndarray) -> tuple[np.ndarray, list[float]]:
        """An RGB picture of the ground truth around points ``(N, 2)`` (a route) and its extent
        [x0, x1, y0, y1] in metres: drivable ground light, hazards dark, obstacles green."""
        layout = self.layout
        lo = np.maximum(xy.min(axis=0) - MARGIN_M, -layout.size_m / 2)
        hi = np.minimum(xy.max(axis=0) + MARGIN_M, layout.size_m / 2)
        (r0, c0), (r1, c1) = self.cells_of(np.stack([lo, hi]))
        step = max(1, int(np.ceil(max(r1 - r0, c1 - c0) / MAX_PX)))
        window = (slice(r0, r1 + 1, step), slice(c0, c1 + 1, step))
        rgb = _COLOURS[layout.material[window]]
        rgb = np.where(self.raster[window][..., None], 0.55 + 0.45 * rgb, 0.35 * rgb)
        rgb[self.obstacle_mask[window] > 0] = (0.1, 0.25, 0.1)
        x0, y0 = layout.texel_centres(np.array(r0), np.array(c0))
        x1, y1 = layout.texel_centres(np.array(r1), np.array(c1))
        return rgb, [float(x0), float(x1), float(y0), float(y1)]
