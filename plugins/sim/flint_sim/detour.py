"""Planning the demonstrator's drives off the trail: minimum-cost paths over what a Husky may
cross, with scikit-image's minimum-cost-path search (``skimage.graph.MCP_Geometric``).

The world is rasterised once at ``CELL_M`` as each cell centre's distance to the nearest
non-traversable texel or obstacle footprint (an exact distance transform at texel resolution,
not a grown grid of whole cells). A cell closer than the lethal radius (the robot's half
diagonal: some heading would touch) is never entered; between it and the full clearance a cell
costs more the closer it is, like the inflation layer of a Nav2 costmap, so a path keeps its
clearance where there is room and squeezes by only where there is none (along a narrow trail
between hazards, say). The trail's own surface costs more than open ground, so a detour really
leaves the trail instead of hugging it.
"""

from __future__ import annotations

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
INFLATION_COST = 5.0
"""Extra cost of a cell at the lethal radius, falling (squared) to none at the full clearance
(the trail costs ``TRAIL_COST``: a detour still leaves it beside hazards and rocks)."""
WINDOW_MARGIN_M = 12.0
"""A search covers the bounding box of its waypoints grown by this much."""
_TRAVERSABLE = lut("traversable") == TRAVERSABLE


class DetourPlanner:
    """Minimum-cost paths between world points over drivable ground, clear of obstacles."""

    def __init__(
        self,
        layout: Layout,
        obstacles: Sequence[tuple[np.ndarray, float]],
        lethal_m: float,
        clear_m: float,
    ) -> None:
        """``lethal_m``: a cell whose centre is closer than this to anything non-traversable is
        never entered; ``clear_m``: from this distance on a cell costs no more than its ground."""
        if not 0 < lethal_m <= clear_m:
            raise ValueError(f"need 0 < lethal_m <= clear_m, got {lethal_m}, {clear_m}")
        self.layout, self.lethal_m, self.clear_m = layout, lethal_m, clear_m
        self.n = max(1, round(layout.size_m / CELL_M))
        self.cell = layout.size_m / self.n
        self.distance = self._distance(obstacles)
        """(n, n) metres from each cell's centre to the nearest bad texel or obstacle."""
        self.hard = self.distance < self.cell / 2
        """Cells the robot's footprint itself must not touch."""
        self.blocked = self.distance < lethal_m
        trail = (
            cv2.resize(
                (layout.trail_distance < layout.trail.half_width.max()).astype(np.float32),
                (self.n, self.n),
                interpolation=cv2.INTER_AREA,
            )
            > 0.5
        )
        closeness = np.clip((clear_m - self.distance) / max(clear_m - lethal_m, 1e-9), 0.0, 1.0)
        self.costs = np.where(trail, TRAIL_COST, 1.0) + INFLATION_COST * closeness**2
        self.costs[self.blocked] = np.inf
        self.grow = int(np.ceil(lethal_m / self.cell))

    def _distance(self, obstacles: Sequence[tuple[np.ndarray, float]]) -> np.ndarray:
        layout = self.layout
        free = _free_mask(layout, obstacles)
        to_bad = np.asarray(cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE))
        centres = (np.arange(self.n) + 0.5) * self.cell
        idx = np.clip((centres / layout.texel_m).astype(int), 0, layout.texels - 1)
        # from a texel's centre to a bad texel's edge, less the cell centre's offset in its texel
        return ((to_bad[np.ix_(idx, idx)] - 0.5 - 0.71) * layout.texel_m).astype(np.float32)

    def cell_of(self, xy: np.ndarray) -> np.ndarray:
        """(row, col) of world ``xy`` (row along y, col along x), clipped to the grid."""
        ij = np.floor((np.asarray(xy, float) + self.layout.size_m / 2) / self.cell).astype(int)
        return np.clip(ij[::-1], 0, self.n - 1)

    def free(self, xy: np.ndarray) -> bool:
        """Whether ``xy`` has the full clearance."""
        r, c = self.cell_of(xy)
        return bool(self.distance[r, c] >= self.clear_m)

    def fits(self, xy: np.ndarray) -> bool:
        """Whether the robot may stand at ``xy`` (any heading)."""
        r, c = self.cell_of(xy)
        return not self.blocked[r, c]

    def plan(self, waypoints: Sequence[np.ndarray]) -> np.ndarray | None:
        """(N, 2) world path through ``waypoints`` in order, spaced like the trail's points, or
        None when a leg is blocked (or a waypoint lies where the robot does not fit)."""
        legs: list[np.ndarray] = []
        for a, b in itertools.pairwise(waypoints):
            leg = self._leg(np.asarray(a), np.asarray(b))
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


def clearance_map(layout: Layout, obstacles: Sequence[tuple[np.ndarray, float]] = ()) -> np.ndarray:
    """(M, M) float32 signed clearance (metres) of each texel from non-traversable ground (and
    the ``obstacles``' discs, where given): about the distance from its centre to the nearest
    boundary between traversable and non-traversable texels, positive on traversable ground and
    negative on the rest (the sign is what ``demonstrator.on_traversable`` says of a point in
    the texel)."""
    free = _free_mask(layout, obstacles)
    to_bad = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    to_free = cv2.distanceTransform(1 - free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    signed = np.where(free > 0, np.asarray(to_bad) - 0.5, 0.5 - np.asarray(to_free))
    return (signed * layout.texel_m).astype(np.float32)


def _free_mask(layout: Layout, obstacles: Sequence[tuple[np.ndarray, float]]) -> np.ndarray:
    """(M, M) uint8: 1 on traversable texels outside every obstacle's disc."""
    free = _TRAVERSABLE[layout.material].astype(np.uint8)
    for xy, radius in obstacles:
        iy, ix = layout.texel_index(np.asarray(xy, float))
        cv2.circle(free, (int(ix), int(iy)), int(np.ceil(radius / layout.texel_m)), 0, -1)
    return free


def _free_start(window: np.ndarray, start: np.ndarray, hard: np.ndarray, grow: int) -> None:
    """Open the lethal margin around the robot's own cell (it stands there, so it fits) at the
    highest cost, but never a cell its footprint must not touch: a robot near a hazard can
    still plan away."""
    r0, c0 = np.maximum(start - grow, 0)
    r1, c1 = start + grow + 1
    near = window[r0:r1, c0:c1]
    near[~np.isfinite(near) & ~hard[r0:r1, c0:c1]] = TRAIL_COST + INFLATION_COST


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
