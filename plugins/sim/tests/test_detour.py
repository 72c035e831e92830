"""The detour planner: an inflation costmap over an exact distance to bad ground."""

from __future__ import annotations

import numpy as np
import pytest

from flint_sim.demonstrator import GUARD_MARGIN_M, HALF_DIAGONAL_M
from flint_sim.detour import DetourPlanner
from flint_sim.ontology import C
from flint_sim.terrain import Layout, Trail

WORLD_M, WORLD_PX = 16.0, 800
LETHAL_M = HALF_DIAGONAL_M + GUARD_MARGIN_M
CLEAR_M = HALF_DIAGONAL_M + 0.5


def _grass(mud) -> tuple[Layout, np.ndarray, np.ndarray]:
    """A 16 m world of short grass at 2 cm texels, mud where ``mud(x, y)`` holds; the trail a
    line far off to the side (it only sets which cells cost the trail's price)."""
    centres = (np.arange(WORLD_PX) + 0.5) * (WORLD_M / WORLD_PX) - WORLD_M / 2
    gx, gy = np.meshgrid(centres, centres)
    material = np.full(gx.shape, C.SHORT_GRASS, np.uint8)
    material[mud(gx, gy)] = C.MUD
    points = np.stack([np.full(20, 7.5), np.linspace(-7.5, 7.5, 20)], axis=1)
    trail = Trail(
        points=points,
        half_width=np.full(len(points), 0.3),
        material=np.full(len(points), C.DIRT_TRAIL, np.uint8),
        edge_noise_m=0.0,
    )
    layout = Layout(
        size_m=WORLD_M,
        heights=np.zeros((9, 9), np.float32),
        material=material,
        region=np.ones(gx.shape, np.uint16),
        trail_distance=np.abs(gx - 7.5).astype(np.float32),
        trail=trail,
    )
    return layout, gx, gy


def _wall_with_gap(gap_m: float):
    """A 0.4 m thick mud wall along x = 0 with a gap of ``gap_m`` centred on y = 0."""
    return lambda x, y: (np.abs(x) < 0.2) & (np.abs(y) > gap_m / 2)


def _clearance_along(path: np.ndarray, layout: Layout, gx: np.ndarray, gy: np.ndarray) -> float:
    """Least distance from the path's points to a mud texel's centre (exact geometry)."""
    mud = layout.material == C.MUD
    mx, my = gx[mud], gy[mud]
    d = np.hypot(path[:, :1] - mx[None, :], path[:, 1:] - my[None, :])
    return float(d.min())


@pytest.mark.parametrize("gap_m", [1.7, 2.0])
def test_a_gap_the_robot_fits_through_without_the_full_clearance_is_passable(
    gap_m: float,
) -> None:
    """A gap wider than the lethal width but narrower than the full clearance: the path
    squeezes through, every point of it farther from the mud than the lethal radius (the
    planner of whole grown cells blocked such gaps, so forest verges left no way off)."""
    layout, gx, gy = _grass(_wall_with_gap(gap_m))
    assert 2 * LETHAL_M < gap_m < 2 * CLEAR_M
    planner = DetourPlanner(layout, [], LETHAL_M, CLEAR_M)
    path = planner.plan([np.array([-4.0, 0.0]), np.array([4.0, 0.0])])
    assert path is not None, f"no way through a {gap_m} m gap"
    assert _clearance_along(path, layout, gx, gy) >= LETHAL_M - 0.02
    assert not planner.free(np.array([0.0, 0.0])) and planner.fits(np.array([0.0, 0.0]))


def test_a_gap_narrower_than_the_robot_is_refused() -> None:
    layout, _, _ = _grass(_wall_with_gap(2 * LETHAL_M - 0.3))
    planner = DetourPlanner(layout, [], LETHAL_M, CLEAR_M)
    assert planner.plan([np.array([-4.0, 0.0]), np.array([4.0, 0.0])]) is None
    assert not planner.fits(np.array([0.0, 0.0]))


def test_where_there_is_room_the_path_keeps_its_clearance() -> None:
    """Straight from start to goal would pass 0.3 m from a mud hole: the path bends round it
    and keeps most of the full clearance, since the room is there."""
    layout, gx, gy = _grass(lambda x, y: np.hypot(x, y) < 0.3)
    planner = DetourPlanner(layout, [], LETHAL_M, CLEAR_M)
    path = planner.plan([np.array([-4.0, 0.6]), np.array([4.0, 0.6])])
    assert path is not None
    assert _clearance_along(path, layout, gx, gy) > 0.5 * (LETHAL_M + CLEAR_M)


def test_obstacles_count_as_bad_ground() -> None:
    layout, _, _ = _grass(lambda x, y: np.zeros_like(x, dtype=bool))
    planner = DetourPlanner(layout, [(np.array([1.0, -2.0]), 0.4)], LETHAL_M, CLEAR_M)
    assert not planner.fits(np.array([1.0, -2.0 + 0.4 + LETHAL_M - 0.1]))
    assert planner.fits(np.array([1.0, -2.0 + 0.4 + LETHAL_M + 0.1]))
    assert planner.free(np.array([1.0, -2.0 + 0.4 + CLEAR_M + 0.1]))
    with pytest.raises(ValueError, match="lethal_m"):
        DetourPlanner(layout, [], CLEAR_M, LETHAL_M)
