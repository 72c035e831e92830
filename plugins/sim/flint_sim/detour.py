"""Planning the demonstrator's drives off the trail: minimum-cost paths over what a Husky may
cross, with scikit-image's minimum-cost-path search (``skimage.graph.MCP_Geometric``).

The world is rasterised once at ``CELL_M``: cells holding any non-traversable ground or an
obstacle's footprint are blocked, then grown by the robot's half diagonal plus a clearance, so a
path of the base's centre keeps the whole chassis on drivable ground. The trail's own surface
costs more than open ground, so a detour really leaves the trail instead of hugging it.
"""

from __future__ import annotations

import copy
import itertools
from collections.abc import Sequence

import cv2
import numpy as np
from skimage.graph import MCP_Geometric

from flint_sim.ontology import TRAVERSABLE, lut
from flint_sim.terrain import TRAIL_SPACING_M, Layout

CELL_M = 0.2
"""Planning grid resolution."""
TRAIL_COST = 4.0
"""Cost of a cell on the trail surface relative to open traversable ground (1)."""
WINDOW_MARGIN_M = 12.0
"""A search covers the bounding box of its waypoints grown by this much."""
_TRAVERSABLE = lut("traversable") == TRAVERSABLE


class DetourPlanner:
    """Minimum-cost paths between world points over drivable ground, clear of obstacles."""

    def __init__(
        self,
        layout: Layout,
        obstacles: Sequence[tuple[np.ndarray, float]],
        robot_half_diagonal_m: float,
        clearance_m: float,
    ) -> None:
        self.layout = layout
        self.n = max(1, round(layout.size_m / CELL_M))
        self.cell = layout.size_m / self.n
        self.hard = self._blocked(obstacles)
        """Cells the robot's footprint itself must not touch (ungrown)."""
        self._trail = (
            cv2.resize(
                (layout.trail_distance < layout.trail.half_width.max()).astype(np.float32),
                (self.n, self.n),
                interpolation=cv2.INTER_AREA,
            )
            > 0.5
        )
        self._grow_by(robot_half_diagonal_m + clearance_m)

    def _grow_by(self, margin_m: float) -> None:
        """Blocked cells grown by ``margin_m`` and the search costs that follow from them."""
        self.grow = int(np.ceil(margin_m / self.cell))
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * self.grow + 1, 2 * self.grow + 1))
        self.blocked = cv2.dilate(self.hard.astype(np.uint8), disk) > 0
        self.costs = np.where(self._trail, TRAIL_COST, 1.0)
        self.costs[self.blocked] = np.inf

    def with_margin(self, margin_m: float) -> DetourPlanner:
        """The same world grown by another margin (the rasterised world is shared, not redone)."""
        other = copy.copy(self)
        other._grow_by(margin_m)
        return other

    def _blocked(self, obstacles: Sequence[tuple[np.ndarray, float]]) -> np.ndarray:
        """(n, n) bool: any non-traversable texel or obstacle footprint in the cell."""
        bad = (~_TRAVERSABLE[self.layout.material]).astype(np.float32)
        blocked = cv2.resize(bad, (self.n, self.n), interpolation=cv2.INTER_AREA) > 0
        mask = blocked.astype(np.uint8)
        for xy, radius in obstacles:
            c = self.cell_of(np.asarray(xy))
            cv2.circle(mask, (int(c[1]), int(c[0])), int(np.ceil(radius / self.cell)), 1, -1)
        return mask > 0

    def cell_of(self, xy: np.ndarray) -> np.ndarray:
        """(row, col) of world ``xy`` (row along y, col along x), clipped to the grid."""
        ij = np.floor((np.asarray(xy, float) + self.layout.size_m / 2) / self.cell).astype(int)
        return np.clip(ij[::-1], 0, self.n - 1)

    def free(self, xy: np.ndarray) -> bool:
        r, c = self.cell_of(xy)
        return not self.blocked[r, c]

    def plan(
        self, waypoints: Sequence[np.ndarray], fallback: DetourPlanner | None = None
    ) -> np.ndarray | None:
        """(N, 2) world path through ``waypoints`` in order, spaced like the trail's points, or
        None when a leg is blocked (or a waypoint lies on blocked ground) here and on the
        ``fallback`` planner's grid (a tighter margin, for legs along a narrowed trail)."""
        legs: list[np.ndarray] = []
        for a, b in itertools.pairwise(waypoints):
            leg = self._leg(np.asarray(a), np.asarray(b))
            if leg is None and fallback is not None:
                leg = fallback._leg(np.asarray(a), np.asarray(b))
            if leg is None:
                return None
            legs.append(leg if not legs else leg[1:])
        return _resample(np.vstack(legs), TRAIL_SPACING_M)

    def _leg(self, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        ca, cb = self.cell_of(a), self.cell_of(b)
        if self.blocked[tuple(cb)]:
            return None
        margin = int(WINDOW_MARGIN_M / self.cell)
        lo = np.maximum(np.minimum(ca, cb) - margin, 0)
        hi = np.minimum(np.maximum(ca, cb) + margin + 1, self.n)
        window = self.costs[lo[0] : hi[0], lo[1] : hi[1]].copy()
        _free_start(window, ca - lo, self.hard[lo[0] : hi[0], lo[1] : hi[1]], self.grow)
        mcp = MCP_Geometric(window, fully_connected=True)
        cum, _ = mcp.find_costs([tuple(ca - lo)], [tuple(cb - lo)])
        if not np.isfinite(cum[tuple(cb - lo)]):
            return None
        cells = np.asarray(mcp.traceback(tuple(cb - lo))) + lo
        return (cells[:, ::-1] + 0.5) * self.cell - self.layout.size_m / 2


def _free_start(window: np.ndarray, start: np.ndarray, hard: np.ndarray, grow: int) -> None:
    """Open the grown margin around the robot's own cell (it stands there, so it fits), but
    never a cell its footprint must not touch: a robot near a hazard can still plan away."""
    r0, c0 = np.maximum(start - grow, 0)
    r1, c1 = start + grow + 1
    near = window[r0:r1, c0:c1]
    near[~np.isfinite(near) & ~hard[r0:r1, c0:c1]] = 1.0


def _resample(path: np.ndarray, spacing: float) -> np.ndarray:
    """A polyline resampled at ``spacing`` after a light smoothing of the grid's staircase."""
    if len(path) > 4:
        k = np.ones(5) / 5
        padded = np.vstack([path[:1].repeat(2, 0), path, path[-1:].repeat(2, 0)])
        path = np.column_stack([np.convolve(padded[:, i], k, mode="valid") for i in (0, 1)])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    if s[-1] < spacing:
        return path[[0, -1]]
    t = np.arange(0.0, s[-1], spacing)
    return np.column_stack([np.interp(t, s, path[:, i]) for i in (0, 1)])
