"""Built-in planner ``mcp``: the minimum-cost path on a costmap (scikit-image's ``MCP_Geometric``).

The costmap is max-pooled to ``cell_m`` cells (0.2 m: a 30 m window plans in about 15 ms). A
cell's weight per metre is ``1 + cost_weight * cost / 100``; cells at or above ``lethal`` are
impassable, and the cells within ``inflation_m`` of them cost a high finite weight, so a path
keeps the chassis off a hazard and a robot that finds itself next to one can still leave.
Unknown cells (-1) weigh as ``unknown_cost``. One Dijkstra pass from the start gives the cost of
every cell; the path ends at the goal when it is reachable, else at the cell that minimises
"cost so far + a distance penalty to the goal", the reachable place nearest the goal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np
from skimage.graph import MCP_Geometric

from flint.core.errors import ConfigError
from flint.core.hookspecs import Register, hookimpl
from flint.core.interfaces import Planner
from flint.core.types import Costmap


@dataclass
class McpPlannerConfig:
    """Options of the minimum-cost-path planner."""

    lethal: int = 65
    """Cells of this cost or more (probability of traversable ≤ 0.35) are impassable."""
    cost_weight: float = 10.0
    """Extra weight of a cost-100 cell over a free one: a metre over it costs as much as
    ``1 + cost_weight`` metres of free ground."""
    unknown_cost: int = 50
    """Cost of unknown cells (-1): unseen ground is neither free nor forbidden."""
    cell_m: float = 0.2
    """Plan on cells this big: a finer costmap is max-pooled to them first (a hazard is never
    pooled away); 0 plans on the costmap's own cells."""
    inflation_m: float = 0.6
    """Lethal cells grow by this radius as a high finite cost (the Husky's half diagonal, so a
    turning chassis clears them): the path keeps the chassis, not just its centre, off them."""

    def __post_init__(self) -> None:
        if not 0 < self.lethal <= 100:
            raise ConfigError(f"planner.lethal must be in 1..100, got {self.lethal}")
        if self.cell_m < 0:
            raise ConfigError(f"planner.cell_m must be >= 0, got {self.cell_m}")
        if self.cost_weight < 0 or not 0 <= self.unknown_cost <= 100 or self.inflation_m < 0:
            raise ConfigError(
                "planner: cost_weight and inflation_m must be >= 0 and unknown_cost in 0..100, "
                f"got {self.cost_weight}, {self.inflation_m}, {self.unknown_cost}"
            )


class McpPlanner(Planner):
    """Minimum-cost path over the costmap's cells (8-connected, geometric step lengths)."""

    name: ClassVar[str] = "mcp"
    Config: ClassVar[type] = McpPlannerConfig

    def weights(self, costmap: Costmap) -> np.ndarray:
        """Per-cell weight per metre (inf = impassable) of ``costmap``."""
        cfg: McpPlannerConfig = self.config
        data = costmap.data
        cost = np.where(data < 0, cfg.unknown_cost, data).astype(np.float64)
        weights = 1.0 + cfg.cost_weight * cost / 100.0
        lethal = data >= cfg.lethal
        radius = int(np.ceil(cfg.inflation_m / costmap.resolution))
        if radius > 0 and lethal.any():
            kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
            grown = cv2.dilate(lethal.astype(np.uint8), kernel).astype(bool) & ~lethal
            weights[grown] = np.maximum(weights[grown], 3.0 * (1.0 + cfg.cost_weight))
        weights[lethal] = np.inf
        return weights

    def plan(
        self, costmap: Costmap, start_xy: np.ndarray, goal_xy: np.ndarray
    ) -> np.ndarray | None:
        cfg: McpPlannerConfig = self.config
        if abs(costmap.origin_yaw) > 1e-9:
            raise ConfigError("the mcp planner takes axis-aligned costmaps (origin_yaw 0)")
        costmap = coarsen(costmap, cfg.cell_m)
        start = _cell(costmap, start_xy)
        if start is None:
            return None
        weights = self.weights(costmap)
        # the robot may stand on what the costmap forbids: it must be able to leave
        weights[start] = min(weights[start], 3.0 * (1.0 + cfg.cost_weight))
        res = costmap.resolution
        mcp = MCP_Geometric(weights, fully_connected=True, sampling=(res, res))
        cumulative, _ = mcp.find_costs([start])
        goal = _cell(costmap, goal_xy)
        if goal is not None and np.isfinite(cumulative[goal]):
            end = goal
        else:
            end = _nearest_reachable(costmap, cumulative, goal_xy, 2.0 * (1.0 + cfg.cost_weight))
        if end == start:
            return None
        cells = np.asarray(mcp.traceback(end), dtype=np.float64)
        xy = np.column_stack(
            [
                costmap.origin_xyz[0] + (cells[:, 1] + 0.5) * res,
                costmap.origin_xyz[1] + (cells[:, 0] + 0.5) * res,
            ]
        )
        xy[0] = np.asarray(start_xy, dtype=np.float64)[:2]
        if end == goal:
            xy[-1] = np.asarray(goal_xy, dtype=np.float64)[:2]
        return xy


def coarsen(costmap: Costmap, cell_m: float) -> Costmap:
    """``costmap`` max-pooled to cells of about ``cell_m`` (an integer factor of its own); a
    pooled cell is unknown only when all its cells are."""
    factor = int(cell_m / costmap.resolution + 1e-6) if cell_m > 0 else 1
    if factor <= 1:
        return costmap
    rows, cols = costmap.height // factor, costmap.width // factor
    blocks = costmap.data[: rows * factor, : cols * factor].reshape(rows, factor, cols, factor)
    data = blocks.max(axis=(1, 3))  # unknown is -1, below every known cost
    return Costmap(
        data.astype(np.int8),
        costmap.resolution * factor,
        costmap.origin_xyz,
        0.0,
        costmap.frame_id,
        costmap.stamp_ns,
    )


def _cell(costmap: Costmap, xy: np.ndarray) -> tuple[int, int] | None:
    """(row, col) of the cell holding ``xy``, None outside the costmap."""
    res = costmap.resolution
    col = int(np.floor((float(xy[0]) - costmap.origin_xyz[0]) / res))
    row = int(np.floor((float(xy[1]) - costmap.origin_xyz[1]) / res))
    if 0 <= row < costmap.height and 0 <= col < costmap.width:
        return row, col
    return None


def _nearest_reachable(
    costmap: Costmap, cumulative: np.ndarray, goal_xy: np.ndarray, penalty: float
) -> tuple[int, int]:
    """The reachable cell minimising cost so far + ``penalty`` x its distance to the goal.

    With the penalty above the highest finite weight, getting a metre nearer the goal always
    beats the cost of that metre, so this is the reachable cell nearest the goal, reached cheaply.
    """
    res = costmap.resolution
    rows, cols = np.indices(cumulative.shape)
    x = costmap.origin_xyz[0] + (cols + 0.5) * res
    y = costmap.origin_xyz[1] + (rows + 0.5) * res
    score = cumulative + penalty * np.hypot(x - float(goal_xy[0]), y - float(goal_xy[1]))
    score[~np.isfinite(cumulative)] = np.inf
    r, c = np.unravel_index(int(np.argmin(score)), score.shape)
    return int(r), int(c)


@hookimpl
def register_planners(register: Register) -> None:
    register(McpPlanner)
