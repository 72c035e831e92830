"""The demonstrator drives like a careful human and never touches non-traversable ground."""

from __future__ import annotations

import numpy as np
import pytest

from flint_sim.config import DriverConfig
from flint_sim.demonstrator import Command
from flint_sim.ontology import C
from flint_sim.simulation import CmdSample, OdomSample, Simulation


def _drive(world, seed: int, seconds: float, driver: DriverConfig | None = None):
    with Simulation(world, seed, driver=driver) as sim:
        samples = list(sim.run(seconds))
        return sim.violations, sim.collisions, samples, sim.layout


@pytest.mark.parametrize(
    ("biome", "seed", "minutes"),
    [
        ("forest", 1, 4.0),
        pytest.param("arid", 2, 10.0, marks=pytest.mark.slow),
        pytest.param("meadow", 3, 10.0, marks=pytest.mark.slow),
    ],
)
def test_long_drive_never_leaves_traversable_ground(
    world_factory, biome: str, seed: int, minutes: float
) -> None:
    """Minutes of driving (1.5 laps of the small loop and more), footprint checked at 50 Hz."""
    violations, collisions, samples, layout = _drive(
        world_factory(biome), seed, minutes * 60, DriverConfig(stops_per_minute=2.0)
    )
    assert violations == 0 and collisions == 0
    odom = [s for s in samples if isinstance(s, OdomSample)]
    xy = np.array([s.T_odom_base[:2, 3] for s in odom])
    travelled = np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()
    assert travelled > 1.2 * layout.trail.length
    assert all(s.hazard == 0 for s in odom)


def test_detours_leave_the_trail_over_several_traversable_materials(world) -> None:
    """Off-trail driving like a person collecting data: verge, grass, litter, gravel, never a
    hazard, back onto the trail afterwards."""
    with Simulation(world, 1, driver=DriverConfig(detours_per_minute=4.0)) as sim:
        odom = [s for s in sim.run(150.0, render=False) if isinstance(s, OdomSample)]
        assert sim.violations == 0 and sim.collisions == 0
        assert sim.driver.detours >= 2
        layout = sim.layout
        wheels = np.concatenate([sim.robot.wheel_contacts_xy(s.T_odom_base) for s in odom])
    iy, ix = layout.texel_index(wheels)
    off = layout.trail_distance[iy, ix] > layout.trail.half_width.max()
    assert off.mean() > 0.1, f"only {off.mean():.0%} of wheel contacts off the trail"
    materials = set(layout.material[iy, ix][off].tolist())
    assert len(materials) >= 2, [by_name_of(m) for m in materials]
    assert off[-200:].mean() < 1.0, "it comes back to the trail"


def by_name_of(cls: int) -> str:
    from flint_sim.ontology import CLASSES

    return CLASSES[cls].name


def test_drives_at_human_speeds_with_stops_and_wander(world) -> None:
    on_trail = DriverConfig(stops_per_minute=3.0, detours_per_minute=0.0)
    _, _, samples, layout = _drive(world, 4, 120.0, on_trail)
    cmds = np.array([(s.command.v, s.command.omega) for s in samples if isinstance(s, CmdSample)])
    moving = cmds[:, 0] > 0.05
    assert 0.02 < (~moving).mean() < 0.5, "stationary segments exist but do not dominate"
    cruise = cmds[moving, 0]
    assert np.percentile(cruise, 90) <= 2.0 + 1e-9 and np.percentile(cruise, 50) >= 0.9
    odom = [s for s in samples if isinstance(s, OdomSample)]
    xy = np.array([s.T_odom_base[:2, 3] for s in odom])
    lateral = [np.min(np.linalg.norm(layout.trail.points - p, axis=1)) for p in xy[::25]]
    assert 0.05 < np.std(lateral) < 0.6, "wanders off the centre line, but not far"


def test_same_seed_same_trajectory(world) -> None:
    def trajectory(seed: int) -> np.ndarray:
        _, _, samples, _ = _drive(world, seed, 5.0)
        return np.array([s.T_odom_base for s in samples if isinstance(s, OdomSample)])

    a, b, c = trajectory(7), trajectory(7), trajectory(8)
    assert np.array_equal(a, b)
    assert not np.allclose(a[-1], c[-1])


@pytest.mark.parametrize("hazard", [C.WATER, C.MUD, C.TALL_GRASS], ids=lambda h: C(h).name)
def test_hazard_ground_slows_the_robot_and_raises_the_flag(world_factory, hazard: int) -> None:
    flat = world_factory(relief_m=0.0, relief_range_m=[])  # no slope to speed it up or down
    with Simulation(flat, 0, controller=lambda T: Command(1.0, 0.0)) as sim:
        lay = sim.layout
        centres = lay.texel_centres(*np.nonzero(lay.material == hazard))
        centres = centres[np.abs(centres).max(axis=1) < lay.size_m / 2 - 5]  # not off the edge
        candidates = centres[:: max(1, len(centres) // 400)]
        # start where the ground 1 m around is most purely this hazard
        ring = np.array([[dx, dy] for dx in (-1.0, 0, 1.0) for dy in (-1.0, 0, 1.0)])
        score = [(lay.material_at(c + ring) == hazard).sum() for c in candidates]
        start = candidates[int(np.argmax(score))] - [0.6, 0.0]
        sim.teleport(start, 0.0)
        samples = [s for s in sim.run(1.0) if isinstance(s, OdomSample)]
    assert any(s.hazard == hazard for s in samples)
    slow = np.mean([s.linear[0] for s in samples[-10:]])
    assert slow < 0.75, f"{hazard}: {slow:.2f} m/s commanded 1.0"


def test_same_command_on_the_trail_reaches_full_speed(world) -> None:
    with Simulation(world, 0, controller=lambda T: Command(1.0, 0.0)) as sim:
        samples = [s for s in sim.run(1.0) if isinstance(s, OdomSample)]
    assert all(s.hazard == 0 for s in samples)
    assert np.mean([s.linear[0] for s in samples[-10:]]) > 0.85


def test_obstacles_collide(world) -> None:
    """Driven straight at a tree trunk, the Husky stops at it instead of passing through."""
    with Simulation(world, 0, controller=lambda T: Command(1.0, 0.0)) as sim:
        tree = next(o for o in sim.scene.obstacles if o.cls == C.TREE)
        sim.teleport(tree.xy - [2.2, 0.0], 0.0)
        xy = np.array([s.T_odom_base[:2, 3] for s in sim.run(4.0) if isinstance(s, OdomSample)])
        assert sim.collisions > 0
    gap = np.linalg.norm(xy - tree.xy, axis=1).min()
    assert gap > tree.radius + 0.4, (
        "the chassis front (0.5 m ahead of base_link) stops at the trunk"
    )


def test_the_driver_keeps_to_the_clear_side_where_a_hazard_eats_into_the_trail(
    world_factory,
) -> None:
    """Where a hazard at the edge narrows the trail, the lateral offset's bound on that side
    narrows with it: the chassis with its margin stays off the hazard."""
    from flint_sim.demonstrator import HALF_DIAGONAL_M

    with Simulation(world_factory(edge_hazards=1.0), 1) as sim:
        driver = sim.driver
        keep = driver.cfg.margin_m + HALF_DIAGONAL_M
        narrowed = 0
        for i in range(len(driver.trail.points)):
            low, high = driver.offset_bounds(i)
            assert low <= high
            left, right = driver.room[i]
            if min(left, right) < driver.trail.half_width[i]:  # a hazard eats into a side
                narrowed += 1
                if left - keep >= -(right - keep):  # room enough for the chassis
                    assert high <= left - keep + 1e-9 and low >= -(right - keep) - 1e-9
        assert narrowed > 0, "no trail point narrowed by a hazard in this world"
