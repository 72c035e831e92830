"""The demonstrator drives like a careful human and never touches non-traversable ground."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from flint_sim.config import DriverConfig
from flint_sim.demonstrator import (
    GUARD_MARGIN_M,
    GUARD_S,
    MAX_DEVIATION_M,
    RECOVERY_FLOOR_M,
    STALL_S,
    STANDING_TICKS,
    Command,
    Demonstrator,
    footprint_points,
    on_traversable,
    rollout,
)
from flint_sim.ontology import C
from flint_sim.recovery import Move
from flint_sim.robot import FOOTPRINT_M
from flint_sim.simulation import CmdSample, OdomSample, Simulation
from flint_sim.terrain import TRAIL_SPACING_M, Layout, Trail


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
        odom = [s for s in sim.run(200.0, render=False) if isinstance(s, OdomSample)]
        assert sim.violations == 0 and sim.collisions == 0
        assert sim.driver.detours >= 2
        layout = sim.layout
        wheels = np.concatenate([sim.robot.wheel_contacts_xy(s.T_odom_base) for s in odom])
    iy, ix = layout.texel_index(wheels)
    off = layout.trail_distance[iy, ix] > layout.trail.half_width.max()
    assert off.mean() > 0.1, f"only {off.mean():.0%} of wheel contacts off the trail"
    materials = set(layout.material[iy, ix][off].tolist())
    assert len(materials) >= 2, [by_name_of(m) for m in materials]
    back = ~off[int(np.argmax(off)) :]  # from the first wheel off the trail on
    edges = np.flatnonzero(np.diff(np.r_[0, back.astype(np.int8), 0]))
    longest = (edges[1::2] - edges[::2]).max(initial=0)  # samples: 4 wheels at 50 Hz
    assert longest >= 4 * 50 * 2, "it comes back to the trail (for 2 s at least) after a detour"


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
    """Where a hazard at the edge narrows the trail over the next metres, the lateral offset's
    bound on that side narrows with it: the chassis with its margin stays off the hazard where
    the ground leaves room for it, and keeps to the middle of the gap where it does not."""
    from flint_sim.demonstrator import HALF_DIAGONAL_M, ROOM_AHEAD_M
    from flint_sim.terrain import TRAIL_SPACING_M

    with Simulation(world_factory(edge_hazards=1.0), 1) as sim:
        driver = sim.driver
        keep = driver.cfg.margin_m + HALF_DIAGONAL_M
        n = len(driver.trail.points)
        window = np.arange(round(ROOM_AHEAD_M / TRAIL_SPACING_M))
        narrowed = 0
        for i in range(n):
            low, high = driver.offset_bounds(i)
            assert low <= high
            left, right = driver.room[(i + window) % n].min(axis=0)
            if min(left, right) < driver.trail.half_width[i]:  # a hazard eats into a side
                narrowed += 1
                if left - keep >= -(right - keep):  # room enough for the chassis
                    assert high <= left - keep + 1e-9 and low >= -(right - keep) - 1e-9
                else:
                    assert low == high == pytest.approx(0.5 * ((left - keep) - (right - keep)))
        assert narrowed > 0, "no trail point narrowed by a hazard in this world"


def test_the_driver_steers_around_hazards_across_the_trail(world_factory) -> None:
    """Puddles and mud across the trail's middle (``lane_hazards``) block the centre line for
    metres at a time, each with a lane beside it; the driver drives through those lanes,
    never touching the hazard, and laps the loop."""
    from flint_sim.demonstrator import _TRAVERSABLE
    from flint_sim.terrain import MIN_LANE_M

    world = world_factory(edge_hazards=1.0, lane_hazards=1.0)
    with Simulation(world, 2, driver=DriverConfig(stops_per_minute=0.0)) as sim:
        trail = sim.driver.trail
        blocked = ~_TRAVERSABLE[sim.layout.material_at(trail.points)]
        assert blocked.sum() >= 20, "no hazard across the trail in this world"
        assert sim.driver.room.sum(axis=1).min() >= MIN_LANE_M  # a lane at every point
        samples = list(sim.run(180.0))
        violations, collisions = sim.violations, sim.collisions
    odom = [s for s in samples if isinstance(s, OdomSample)]
    xy = np.array([s.T_odom_base[:2, 3] for s in odom])
    passed = {trail.nearest(p) for p in xy[::10]}
    assert violations == 0 and collisions == 0
    assert all(s.hazard == 0 for s in odom)
    assert blocked[sorted(passed)].sum() >= 10, "the drive never passed a blocked stretch"
    assert np.linalg.norm(np.diff(xy, axis=0), axis=1).sum() > 0.8 * trail.length


_MUD_CENTRE, _MUD_RADIUS = np.array([4.1, 1.75]), 1.0
_START = np.array([4.9, 0.3])
"""Where the guard tests stand, facing along the trail (+y): on a bend, beside the mud."""


_WORLD_M, _WORLD_PX = 16.0, 800
"""The guard tests' worlds: 16 m of dirt trail at 2 cm texels."""


def _texel_centres() -> tuple[np.ndarray, np.ndarray]:
    """(x, y) of every texel centre of the guard tests' worlds, [iy, ix] (iy grows with y)."""
    centres = (np.arange(_WORLD_PX) + 0.5) * (_WORLD_M / _WORLD_PX) - _WORLD_M / 2
    gx, gy = np.meshgrid(centres, centres)
    return gx, gy


def _dirt_layout(mud: np.ndarray, points: np.ndarray, trail_distance: np.ndarray) -> Layout:
    """A flat guard-test world of dirt trail, mud where ``mud`` holds, the trail through
    ``points`` (3 m wide)."""
    material = np.full(mud.shape, C.DIRT_TRAIL, np.uint8)
    material[mud] = C.MUD
    trail = Trail(
        points=points,
        half_width=np.full(len(points), 1.5),
        material=np.full(len(points), C.DIRT_TRAIL, np.uint8),
        edge_noise_m=0.0,
    )
    return Layout(
        size_m=_WORLD_M,
        heights=np.zeros((9, 9), np.float32),
        material=material,
        region=np.ones(mud.shape, np.uint16),
        trail_distance=trail_distance.astype(np.float32),
        trail=trail,
    )


def _bend_with_mud(mud: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None) -> Layout:
    """A 16 m world of dirt trail at 2 cm texels, the trail a circle of 5 m radius (a bend
    everywhere), mud where ``mud(x, y)`` holds (default: a disc just inside the bend, ahead
    of ``_START``)."""
    gx, gy = _texel_centres()
    if mud is None:
        wet = np.hypot(gx - _MUD_CENTRE[0], gy - _MUD_CENTRE[1]) < _MUD_RADIUS
    else:
        wet = mud(gx, gy)
    theta = np.linspace(0.0, 2 * np.pi, 126, endpoint=False)
    circle = 5.0 * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    return _dirt_layout(wet, circle, np.abs(np.hypot(gx, gy) - 5.0))


def _mud_gap(xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(S,) metres from the footprint at each pose to the mud disc (negative: in it), from
    the geometry itself (a dense grid over the chassis), not from the texel grid."""
    length, width = FOOTPRINT_M
    gx, gy = np.meshgrid(
        np.linspace(-length / 2, length / 2, 51), np.linspace(-width / 2, width / 2, 35)
    )
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    px = xy[:, :1] + c * gx.ravel() - s * gy.ravel()
    py = xy[:, 1:] + s * gx.ravel() + c * gy.ravel()
    return (np.hypot(px - _MUD_CENTRE[0], py - _MUD_CENTRE[1]) - _MUD_RADIUS).min(axis=1)


def _swept(xy: np.ndarray, yaw: float, cmd: Command) -> tuple[np.ndarray, np.ndarray]:
    """Poses every 2 ms of the unicycle driving ``cmd`` for the guard's ``GUARD_S``."""
    t = np.linspace(0.0, GUARD_S, 401)
    yaws = yaw + cmd.omega * t
    if abs(cmd.omega) < 1e-12:
        return xy + cmd.v * t[:, None] * np.array([np.cos(yaw), np.sin(yaw)]), yaws
    r = cmd.v / cmd.omega
    offset = np.stack([np.sin(yaws) - np.sin(yaw), np.cos(yaw) - np.cos(yaws)], axis=1)
    return xy + r * offset, yaws


@pytest.mark.parametrize("yaw_offset", [-0.3, 0.0, 0.3])
def test_a_held_robot_never_moves_closer_to_the_mud_beside_it(yaw_offset: float) -> None:
    """Beside a mud patch at a bend, held by its guard (it has stood ``STANDING_TICKS``), the
    driver may still move, but no command the guard lets through sweeps the footprint (corners
    turning on the spot included, between any two rollout samples) closer to the mud than it
    is, or than the margin where it is further. The guard used to drop its margin here: on a
    10-minute arid drive (seed 13) it turned the held robot on the spot until the footprint
    was within a texel of a mud patch, where the robot stood until it slid into the mud."""
    layout = _bend_with_mud()
    driver = Demonstrator(layout, DriverConfig(), np.random.default_rng(0), 0.1)
    xy, yaw = _START, np.pi / 2 + yaw_offset
    assert on_traversable(layout, footprint_points(xy, yaw, 12))
    now = float(_mud_gap(xy[None, :], np.array([yaw]))[0])
    assert 0.0 < now < GUARD_MARGIN_M, f"the start is {now:.3f} m from the mud"
    tolerance = layout.texel_m  # the guard sees the mud on the texel grid
    moved = 0
    for v in (0.1, 0.3, 0.8):
        for omega in (-1.0, -0.4, 0.0, 0.4, 1.0):
            driver.standing, driver.hemmed = STANDING_TICKS, False
            out = driver._guarded(xy, yaw, Command(v, omega))
            gap = _mud_gap(*_swept(xy, yaw, out))
            assert gap.min() >= min(now, GUARD_MARGIN_M) - tolerance, (
                f"command ({v}, {omega}) became ({out.v}, {out.omega}): the footprint comes "
                f"within {gap.min():.3f} m of the mud, {now:.3f} m at the start"
            )
            moved += out != Command(0.0, 0.0)
    assert moved > 0, "held beside the mud it only ever stands: it must find a way out"


def test_the_guard_sees_a_strip_of_mud_narrower_than_its_old_samples() -> None:
    """A 4 cm strip of mud ahead, between where the guard's old 6 x 6 grid over the footprint
    fell: the guard still keeps the footprint off it, whatever the speed (a 10-minute arid
    drive, seed 13, drove into such an intrusion the old grid never saw)."""
    left = _START[0] + 0.30  # the robot's right side (it faces +y) is 0.335 m out

    def strip(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return (x > left) & (x < left + 0.04) & (y > _START[1] + 0.65)

    layout = _bend_with_mud(strip)
    driver = Demonstrator(layout, DriverConfig(), np.random.default_rng(0), 0.1)
    yaw = np.pi / 2
    assert on_traversable(layout, footprint_points(_START, yaw, 12))
    for v in (0.3, 0.8, 1.5):
        driver.standing, driver.hemmed = 0, False
        out = driver._guarded(_START, yaw, Command(v, 0.0))
        swept = [footprint_points(p, a, 41) for p, a in zip(*_swept(_START, yaw, out), strict=True)]
        assert on_traversable(layout, np.concatenate(swept)), (
            f"({v}, 0) became ({out.v}, {out.omega}): the footprint runs into the strip"
        )


_GAP_X = (1.0, 3.0)
_GAP_HALF_M = 0.72
"""A 1.44 m gap between two mud banks, on a straight trail along +x (the arid 6 pocket)."""


def _gap_layout() -> Layout:
    """A 16 m world of dirt trail at 2 cm texels, a straight trail along y = 0 (3 m wide),
    mud on both sides of it for ``_GAP_X`` leaving a ``2 * _GAP_HALF_M`` gap."""
    gx, gy = _texel_centres()
    banks = (gx > _GAP_X[0]) & (gx < _GAP_X[1]) & (np.abs(gy) > _GAP_HALF_M) & (np.abs(gy) < 3)
    x = np.arange(-7.0, 7.0, 0.25)
    return _dirt_layout(banks, np.stack([x, np.zeros_like(x)], axis=1), np.abs(gy))


def _in_gap_mouth(yaw: float) -> np.ndarray:
    """The base position at ``yaw`` that puts the footprint's front-left corner in the gap's
    mouth, 11 cm from the corner of the left bank."""
    corner = np.array([0.5 * FOOTPRINT_M[0], 0.5 * FOOTPRINT_M[1]])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([_GAP_X[0] - 0.05, _GAP_HALF_M - 0.10]) - np.array(
        [c * corner[0] - s * corner[1], s * corner[0] + c * corner[1]]
    )


def _pose(xy: np.ndarray, yaw: float) -> np.ndarray:
    """The 4x4 base pose at ``xy`` heading ``yaw``."""
    T = np.eye(4)
    T[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    T[:2, 3] = xy
    return T


def _bank_gap(xy: np.ndarray, yaw: float) -> float:
    """Metres from the footprint to the mud banks (negative: in one), from the geometry (a
    dense grid over the chassis), not from the texel grid."""
    pts = footprint_points(xy, yaw, 41)
    px, py = pts[:, 0], np.abs(pts[:, 1])  # the banks mirror each other across the trail
    dx = np.maximum(np.maximum(_GAP_X[0] - px, px - _GAP_X[1]), 0.0)
    dy = np.maximum(np.maximum(_GAP_HALF_M - py, py - 3.0), 0.0)
    outside = np.hypot(dx, dy)
    return float(np.where(outside > 0, outside, -1.0).min())


def test_a_robot_stuck_at_a_narrow_gap_backs_up_turns_and_drives_through() -> None:
    """At the mouth of a gap between mud banks, at an angle, a corner 11 cm from the mud (inside
    the guard's margin, as slip leaves it): every move ahead comes closer, so the guard makes it
    stand (without the manoeuvre it stood the whole 90 s here). The driver then plans a manoeuvre (back up, turn, drive on) and goes through the
    gap, never closer to the mud than ``RECOVERY_FLOOR_M`` (less the texel grid). Before, it
    stood there for the rest of a 10-minute drive (arid 6: 484 s)."""
    layout = _gap_layout()
    cfg = DriverConfig(detours_per_minute=0.0, stops_per_minute=0.0)
    driver = Demonstrator(layout, cfg, np.random.default_rng(0), 0.1)
    yaw = 0.5  # 29 degrees off the trail, towards the left bank
    xy = _in_gap_mouth(yaw)
    start = _bank_gap(xy, yaw)
    assert 0.0 < start < GUARD_MARGIN_M, start
    stood = 0
    closest = start
    for _ in range(900):  # 90 s at 10 Hz, the unicycle exactly
        cmd = driver.command(_pose(xy, yaw))
        stood += cmd == Command(0.0, 0.0)
        poses, yaws = rollout(xy, yaw, cmd, 0.1)
        xy, yaw = poses[-1], float(yaws[-1])
        closest = min(closest, _bank_gap(xy, yaw))
        if xy[0] > _GAP_X[1] + 1.0:
            break
    assert xy[0] > _GAP_X[1] + 1.0, (
        f"stuck at {xy.round(2)}, yaw {yaw:.2f} ({stood} ticks standing)"
    )
    assert driver.recoveries >= 1
    assert closest >= RECOVERY_FLOOR_M - layout.texel_m, closest


@pytest.mark.parametrize("towards_mud", [True, False])
def test_a_manoeuvre_stretch_stops_short_of_breaking_its_floor(towards_mud: bool) -> None:
    """A skid-steer's turn on the spot drifts, so a manoeuvre's straight stretch may start
    somewhere other than planned, heading for the mud: it stops (and is planned anew) while the
    footprint is still above its floor, not once it is under it (a 600 s meadow drive put the
    footprint 3 cm into a puddle that way); heading away it drives on."""
    layout = _bend_with_mud()
    driver = Demonstrator(layout, DriverConfig(), np.random.default_rng(0), 0.1)
    to_mud = _MUD_CENTRE - _START
    yaw = float(np.arctan2(to_mud[1], to_mud[0]))
    heading = np.array([np.cos(yaw), np.sin(yaw)])
    xy = _START.copy()
    for _ in range(200):  # step towards the mud until the footprint is just clear of it
        if _mud_gap((xy + 0.01 * heading)[None, :], np.array([yaw]))[0] < 0.08:
            break
        xy = xy + 0.01 * heading
    if not towards_mud:  # the same footprint, the stretch heading the other way
        yaw, heading = yaw + np.pi, -heading
    now = float(driver._clearance_at(xy, yaw).min())
    assert 0.0 < now < 0.12
    goal = xy + 2.0 * heading
    driver.manoeuvre = [Move("forward", float(goal[0]), float(goal[1]), yaw)]
    driver.manoeuvre_floor, driver.manoeuvre_until = now, driver.t + 60.0
    cmd = driver._manoeuvre_step(xy, yaw)
    if towards_mud:
        assert cmd == Command(0.0, 0.0) and driver.manoeuvre is None
    else:
        assert cmd.v > 0 and driver.manoeuvre is not None


@pytest.mark.parametrize("drawn_stop", [False, True])
def test_a_robot_that_gets_nowhere_is_given_a_manoeuvre_whatever_the_guard_counts(
    drawn_stop: bool,
) -> None:
    """The guard's count of standing ticks restarts whenever the driver gives a detour up or
    plans a way back, so it can miss a robot that stays put (a 600 s arid drive stood 400 s
    beside a bush that way). A robot that has not got anywhere for ``STALL_S`` gets a
    manoeuvre planned however its commands went (here it is driving on as far as the guard
    knows: its wheels are spinning); a stop the driver drew itself is no stall."""
    layout = _gap_layout()
    cfg = DriverConfig(detours_per_minute=0.0, stops_per_minute=0.0)
    driver = Demonstrator(layout, cfg, np.random.default_rng(0), 0.1)
    T = np.eye(4)
    T[:2, 3] = [-4.0, 0.0]  # on the trail's centre line, heading along it, nothing near
    if drawn_stop:
        driver.stop_until = 1e9
    ticks = 0
    while driver.recoveries == 0 and ticks < 3 * STALL_S / 0.1:
        cmd = driver.command(T)
        ticks += 1
        assert driver.standing < STANDING_TICKS
    if drawn_stop:
        assert driver.recoveries == 0 and cmd == Command(0.0, 0.0)
        return
    assert cmd.v > 0  # what it commanded while it got nowhere
    assert driver.recoveries == 1 and driver.stalls == 1
    assert STALL_S <= ticks * 0.1 <= STALL_S + 0.3, ticks
    assert driver.manoeuvre  # the way on is being driven


def test_a_robot_with_no_way_on_is_given_the_held_guard() -> None:
    """On the trail, the guard making the robot stand and no way on found (no path to the trail
    ahead, no manoeuvre: a hilly 600 s forest drive, seed 5, stood 94 s so): the standing count
    is not restarted, so the held guard takes over and creeps the robot away, moves that never
    bring it closer to the mud. Before, the count restarted every ``STANDING_TICKS`` with the
    held guard never reached."""
    layout = _gap_layout()
    cfg = DriverConfig(detours_per_minute=0.0, stops_per_minute=0.0)
    driver = Demonstrator(layout, cfg, np.random.default_rng(0), 0.1)
    driver.planner.plan = lambda *_: None  # type: ignore[method-assign]  # no way on
    driver.next_recovery = np.inf  # and no manoeuvre
    yaw = 0.5
    xy = _in_gap_mouth(yaw)
    start, closest = xy.copy(), _bank_gap(xy, yaw)
    for _ in range(300):
        cmd = driver.command(_pose(xy, yaw))
        poses, yaws = rollout(xy, yaw, cmd, 0.1)
        xy, yaw = poses[-1], float(yaws[-1])
        closest = min(closest, _bank_gap(xy, yaw))
    assert driver.held_guarded > 0
    assert np.linalg.norm(xy - start) > 0.5, xy
    assert closest >= min(_bank_gap(start, 0.5), GUARD_MARGIN_M) - layout.texel_m, closest


@pytest.mark.parametrize("resume", [True, False])
def test_a_driver_drifted_off_a_detour_drives_back_onto_it_or_to_the_trail(resume: bool) -> None:
    """With ``resume_detours``, drifted further than ``MAX_DEVIATION_M`` from a detour's path
    (a skid-steer on a side slope, say), the driver plans its way back onto the path a few
    metres on and keeps the rest of the detour; without, it gives the detour up for the way back
    to the trail (on hilly ground that halved the time spent off the trail)."""
    layout = _gap_layout()
    cfg = DriverConfig(detours_per_minute=0.0, stops_per_minute=0.0, resume_detours=resume)
    driver = Demonstrator(layout, cfg, np.random.default_rng(0), 0.1)
    x = np.arange(-6.0, 0.0, TRAIL_SPACING_M)
    detour = np.stack([x, np.full_like(x, 4.0)], axis=1)  # 4 m beside the trail, dirt all along
    driver.path, driver.path_index = detour.copy(), 0
    T = np.eye(4)
    T[:2, 3] = detour[8] + [0.0, MAX_DEVIATION_M + 0.15]  # drifted 0.5 m to the side
    driver.v = 1.0
    driver.command(T)
    assert driver.path is not None
    if not resume:  # to the trail (y = 0), a few metres ahead
        assert driver.resumes == 0 and driver.rejoins == 1
        assert abs(driver.path[-1][1]) < 0.3 and driver.path[-1][0] > T[0, 3]
        return
    assert driver.resumes == 1 and driver.rejoins == 0
    np.testing.assert_allclose(driver.path[-1], detour[-1])  # the rest of the detour is kept
    assert np.linalg.norm(driver.path[0] - T[:2, 3]) < 0.3  # from where the robot is
    back_on = np.linalg.norm(detour[None, :, :] - driver.path[:, None, :], axis=2).min(axis=1)
    assert (back_on[len(driver.path) // 2 :] < 0.05).all()  # and on the old path from then on
