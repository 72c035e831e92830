"""The planner plugin kind, the built-in mcp planner, the rolling costmap and pure pursuit."""

from __future__ import annotations

import numpy as np
import pytest

from flint.core.errors import ConfigError
from flint.core.interfaces import Planner
from flint.core.navigation import PurePursuit, RollingCostmap
from flint.core.registry import Registry
from flint.core.types import Costmap
from flint.plugins.planners import McpPlanner, McpPlannerConfig


def grid(data: np.ndarray, origin: tuple[float, float] = (0.0, 0.0), res: float = 0.1) -> Costmap:
    return Costmap(data.astype(np.int8), res, (origin[0], origin[1], 0.0), 0.0, "odom", 0)


def wall() -> Costmap:
    """10 x 10 m free, a lethal wall across y 4..6 m from x 2 to 8 m."""
    data = np.zeros((100, 100))
    data[40:60, 20:80] = 100
    return grid(data)


def clearance(path: np.ndarray) -> float:
    """Smallest distance of a path to the wall's rectangle."""
    dx = np.maximum(np.maximum(2.0 - path[:, 0], path[:, 0] - 8.0), 0)
    dy = np.maximum(np.maximum(4.0 - path[:, 1], path[:, 1] - 6.0), 0)
    return float(np.hypot(dx, dy).min())


def test_mcp_is_registered_as_a_planner() -> None:
    reg = Registry.load()
    assert "mcp" in reg.names("planner")
    assert issubclass(McpPlanner, Planner)


def test_the_path_goes_around_a_lethal_wall_with_the_chassis_clear() -> None:
    path = McpPlanner().plan(wall(), np.array([5.0, 1.0]), np.array([5.0, 9.0]))
    assert path is not None
    assert np.allclose(path[0], [5, 1]) and np.allclose(path[-1], [5, 9])
    assert clearance(path) >= 0.6 - 0.1  # inflation_m, less one cell of discretisation
    # around the nearer end (x 8 is 3 m away, x 2 is 3 m too: either), not through it
    assert path[:, 0].max() > 8.0 or path[:, 0].min() < 2.0


def test_costly_cells_are_avoided_when_a_detour_is_cheap() -> None:
    data = np.zeros((100, 100))
    data[:, 45:55] = 50  # a costly (not lethal) strip along y ...
    data[0:70, 40:60] = 50
    cm = grid(data)
    path = McpPlanner().plan(cm, np.array([5.0, 1.0]), np.array([5.0, 9.0]))
    straight = McpPlanner(McpPlannerConfig(cost_weight=0.0)).plan(
        cm, np.array([5.0, 1.0]), np.array([5.0, 9.0])
    )
    assert path is not None and straight is not None
    assert np.abs(straight[:, 0] - 5.0).max() < 0.2  # indifferent to cost: the straight line
    assert np.abs(path[:, 0] - 5.0).max() > 0.9  # weighing cost: around the strip


def test_an_unreachable_goal_gives_the_reachable_cell_nearest_it() -> None:
    path = McpPlanner().plan(wall(), np.array([5.0, 1.0]), np.array([5.0, 5.0]))
    assert path is not None
    assert 3.0 < path[-1][1] < 4.0 and abs(path[-1][0] - 5.0) < 0.3
    outside = McpPlanner().plan(wall(), np.array([5.0, 1.0]), np.array([5.0, 50.0]))
    assert outside is not None and outside[-1][1] > 9.5  # the far edge, towards the goal


def test_no_path_from_outside_the_costmap_or_when_boxed_in() -> None:
    assert McpPlanner().plan(wall(), np.array([-1.0, 1.0]), np.array([5.0, 9.0])) is None
    data = np.full((100, 100), 100)
    data[10, 50] = 0
    assert McpPlanner().plan(grid(data), np.array([5.05, 1.05]), np.array([5.0, 9.0])) is None


def test_unknown_cells_weigh_as_configured() -> None:
    data = np.zeros((100, 100))
    data[0:80, 30:70] = -1  # unknown block between start and goal
    cm = grid(data)
    start, goal = np.array([5.0, 1.0]), np.array([5.0, 9.0])
    cheap = McpPlanner(McpPlannerConfig(unknown_cost=0)).plan(cm, start, goal)
    dear = McpPlanner(McpPlannerConfig(unknown_cost=100)).plan(cm, start, goal)
    assert cheap is not None and dear is not None
    assert np.abs(cheap[:, 0] - 5.0).max() < 0.2
    assert np.abs(dear[:, 0] - 5.0).max() > 1.9


def test_planner_options_are_checked() -> None:
    with pytest.raises(ConfigError, match="lethal"):
        McpPlannerConfig(lethal=0)
    with pytest.raises(ConfigError, match="unknown_cost"):
        McpPlannerConfig(unknown_cost=200)


def test_rolling_costmap_fuses_offset_frames_and_remembers_what_left_the_view() -> None:
    rolling = RollingCostmap(10.0, 0.1, alpha=0.5)
    a = np.full((20, 20), -1)
    a[:10] = 80
    rolling.fuse(grid(a, (1.0, 1.0)), np.array([1.5, 1.5]))
    b = np.full((20, 20), 20)
    rolling.fuse(grid(b, (1.5, 1.0)), np.array([1.5, 1.5]))
    assert rolling.cost_at(np.array([[1.05, 1.05]]))[0] == pytest.approx(80)  # only a saw it
    assert rolling.cost_at(np.array([[1.75, 1.05]]))[0] == pytest.approx(50)  # 80, then 20
    assert rolling.cost_at(np.array([[3.25, 1.05]]))[0] == pytest.approx(20)  # only b
    assert rolling.cost_at(np.array([[2.25, 2.55]]))[0] == pytest.approx(20)  # a: unknown
    assert np.isnan(rolling.cost_at(np.array([[1.05, 2.55]]))[0])  # a: unknown; b: not there
    fused = rolling.costmap()
    assert fused.data.dtype == np.int8 and (fused.data == -1).mean() > 0.9
    # the robot drives 4 m on: the window moves, the cells it still covers are kept
    rolling.recentre(np.array([5.5, 1.5]))
    assert rolling.cost_at(np.array([[1.75, 1.05]]))[0] == pytest.approx(50)
    rolling.recentre(np.array([40.0, 1.5]))
    assert np.isnan(rolling.cost_at(np.array([[1.75, 1.05]]))[0])


def test_rolling_costmap_refuses_grids_it_cannot_align() -> None:
    rolling = RollingCostmap(10.0, 0.1)
    base = Costmap(np.zeros((5, 5), np.int8), 0.1, (0, 0, 0), 0.0, "base_link", 0)
    with pytest.raises(ConfigError, match="odom"):
        rolling.fuse(base, np.zeros(2))
    with pytest.raises(ConfigError, match="resolution"):
        rolling.fuse(grid(np.zeros((5, 5)), res=0.2), np.zeros(2))


def pose(x: float, y: float, yaw: float) -> np.ndarray:
    T = np.eye(4)
    T[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    T[:2, 3] = [x, y]
    return T


def test_pure_pursuit_steers_towards_the_path() -> None:
    pp = PurePursuit(lookahead_m=1.0, speed_mps=1.0, max_omega=1.0)
    line = np.column_stack([np.linspace(0, 10, 101), np.zeros(101)])
    v, w = pp.command(pose(0, 0, 0), line)
    assert v == pytest.approx(1.0) and w == pytest.approx(0.0, abs=1e-9)
    v, w = pp.command(pose(0, -0.5, 0), line)  # right of the path: turn left
    assert v > 0 and w > 0
    v, w = pp.command(pose(5, 0, np.pi), line[60:])  # facing away: turn on the spot
    assert v == 0 and abs(w) == pytest.approx(1.0)
    assert pp.command(pose(10, 0, 0), line) == (0.0, 0.0)  # at the end
    assert pp.command(pose(0, 0, 0), None) == (0.0, 0.0)
    v, w = pp.command(pose(0, 0, 0), np.array([[0.0, 0.0], [0.2, 1.0]]))  # a sharp turn
    assert abs(w) <= 1.0 + 1e-9 and v < 1.0


def test_coarse_planning_keeps_every_hazard() -> None:
    from flint.plugins.planners import coarsen

    data = np.full((10, 10), -1)
    data[0, 0] = 100  # one lethal cell in an otherwise unknown block
    data[4:6, 4:6] = 10
    data[5, 5] = 30
    coarse = coarsen(grid(data), 0.2)
    assert coarse.data.shape == (5, 5) and coarse.resolution == pytest.approx(0.2)
    assert coarse.data[0, 0] == 100 and coarse.data[2, 2] == 30 and coarse.data[4, 4] == -1
    assert coarsen(grid(data), 0.0) is not None and coarsen(grid(data), 0.0).data.shape == (10, 10)
