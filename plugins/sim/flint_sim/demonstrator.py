"""A scripted driver that collects data like a person would: mostly on the trail, with
detours over drivable ground beside it, varying speed, occasional stops, and a guard that never
lets the footprint leave drivable ground.

On the trail it steers by pure pursuit towards a point ahead on the centre line shifted by a
slowly wandering lateral offset, bounded so the chassis stays on the trail surface. Every so
often (``detours_per_minute``) it leaves: a minimum-cost path (:mod:`flint_sim.detour`) from where
it is, through a waypoint several metres to the side, back to the trail further on, over
traversable ground only (verge, grass, gravel, leaf litter) and clear of obstacles. Before each
command a short rollout of the footprint is checked against the material map; on the trail the
driver falls back to the centre line, on a detour it heads back to the trail.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flint_sim.config import DriverConfig
from flint_sim.detour import DetourPlanner
from flint_sim.noise import draw
from flint_sim.ontology import TRAVERSABLE, lut
from flint_sim.robot import FOOTPRINT_M
from flint_sim.terrain import TRAIL_SPACING_M, Layout

MAX_ACCEL = 0.8
MAX_OMEGA = 1.0
MAX_LATERAL_ACCEL = 0.6
DETOUR_SPEED_MPS = 1.2
HALF_DIAGONAL_M = 0.5 * float(np.hypot(*FOOTPRINT_M))
"""Half the chassis diagonal: how far a corner reaches from the base when it turns."""
REJOIN_AHEAD_M = (4.0, 8.0, 12.0, 2.0, 16.0)
"""Trail points (metres ahead of the nearest) tried in turn as the goal of a way back."""
MAX_DEVIATION_M = 0.35
"""Furthest the driver lets itself drift from a detour path before planning anew."""
GUARD_S = 0.8
"""How far ahead the footprint guard checks each command."""
GUARD_MARGIN_M = 0.12
"""The guard's footprint is this much larger on every side (the robot's momentum)."""
STANDING_TICKS = 10
"""After this many ticks standing, the detour is given up (on the trail: a way on is planned)
and the guard drops its margin."""
HEADING_GAIN = 2.0
"""Yaw rate per radian of heading error towards the detour path's look-ahead point."""
DETOUR_RUNUP_M = 2.5
"""A detour leaves from the trail this far ahead, so it starts in the robot's heading."""
DETOUR_RETRY_S = 3.0
"""After a detour found no way, the driver tries again this much later."""
DETOUR_SEARCH_M = 12.0
"""How far along the trail a detour looks for a place wide enough to leave or rejoin it."""
ROOM_AHEAD_M = 3.0
"""The driver keeps the lateral room of this much trail ahead (hazards at the edge)."""
ROOM_STEP_M = 0.05
"""Step along a trail point's normal when measuring that room."""
_TRAVERSABLE = lut("traversable") == TRAVERSABLE


@dataclass(frozen=True)
class Command:
    """A body velocity command: forward speed (m/s) and yaw rate (rad/s)."""

    v: float
    omega: float


def _yaw(T: np.ndarray) -> float:
    return float(np.arctan2(T[1, 0], T[0, 0]))


def footprint_points(xy: np.ndarray, yaw: float, n: int = 4, margin_m: float = 0.0) -> np.ndarray:
    """(n*n, 2) samples over the chassis footprint at pose (xy, yaw), grown by ``margin_m``."""
    length, width = FOOTPRINT_M[0] + 2 * margin_m, FOOTPRINT_M[1] + 2 * margin_m
    gx, gy = np.meshgrid(
        np.linspace(-length / 2, length / 2, n), np.linspace(-width / 2, width / 2, n)
    )
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([xy[0] + c * gx - s * gy, xy[1] + s * gx + c * gy], axis=-1).reshape(-1, 2)


def on_traversable(layout: Layout, points: np.ndarray) -> bool:
    """Whether every point lies on traversable ground material."""
    return bool(_TRAVERSABLE[layout.material_at(points)].all())


class Demonstrator:
    """Trail follower; call :meth:`command` at the control rate with the current base pose."""

    def __init__(
        self,
        layout: Layout,
        cfg: DriverConfig,
        rng: np.random.Generator,
        dt: float,
        obstacles: Sequence[tuple[np.ndarray, float]] = (),
    ) -> None:
        self.layout, self.cfg, self.rng, self.dt = layout, cfg, rng, dt
        self.trail = layout.trail
        self.room = _side_room(layout)
        """(N, 2) drivable ground beside each trail point: metres to the left, to the right."""
        self.planner = DetourPlanner(layout, obstacles, HALF_DIAGONAL_M, cfg.clearance_m)
        self.rescue = self.planner.with_margin(HALF_DIAGONAL_M)
        """Tighter grid (no clearance) to get back when the detour grid has no way."""
        self.path: np.ndarray | None = None
        """The detour being driven ((N, 2) world points), None on the trail."""
        self.path_index = 0
        self.next_detour = self._draw_detour_wait()
        self.detours = 0
        """Detours started so far."""
        self.rejoins = 0
        """Times the driver left a detour's plan and planned its way back."""
        self.held = 0
        """Control ticks spent standing off the trail because no way back was found."""
        self.guarded = 0
        """Commands the footprint guard replaced (slower, turning on the spot, standing)."""
        self.standing = 0
        """Consecutive ticks the guard has made the robot stand."""
        self.index: int | None = None
        self.offset = 0.0
        self.steer_noise = 0.0
        self.v = 0.0
        self.cruise = draw(rng, cfg.speed_mps)
        self.next_cruise_change = float(rng.uniform(5, 15))
        self.next_stop = self._draw_stop_wait()
        self.stop_until = -1.0
        self.t = 0.0

    def _draw_detour_wait(self) -> float:
        rate = self.cfg.detours_per_minute / 60.0
        return float(self.rng.exponential(1 / rate)) if rate > 0 else np.inf

    def _start_detour(self, xy: np.ndarray, i: int) -> None:
        """Plan a detour from ``xy`` (nearest trail point ``i``): from the first trail point
        ahead where the trail is wide enough to leave, through the first drivable waypoint to the
        side (a random order of sides and distances; a leg that finds no way with the clearance
        tried on the tight grid), back to the first such point about the drawn length on. When
        nothing is reachable (hazards lining the trail, say) it tries again ``DETOUR_RETRY_S``
        later, not a whole drawn wait later."""
        self.next_detour = self.t + DETOUR_RETRY_S
        n = len(self.trail.points)
        anchor = self._free_trail_point(i + round(DETOUR_RUNUP_M / TRAIL_SPACING_M))
        if anchor is None:
            return
        length = draw(self.rng, self.cfg.detour_length_m)
        end = self._free_trail_point(anchor + round(length / TRAIL_SPACING_M))
        if end is None:
            return
        lo, hi = self.cfg.detour_offset_m
        candidates = [
            (frac, side, off)
            for frac in (0.5, 0.35, 0.65)
            for side in (-1.0, 1.0)
            for off in np.linspace(lo, hi, 6)
        ]
        for k in self.rng.permutation(len(candidates)):
            frac, side, off = candidates[k]
            mid = (anchor + round(frac * length / TRAIL_SPACING_M)) % n
            tangent = self.trail.tangent(mid)
            normal = np.array([-tangent[1], tangent[0]])
            via = self.trail.points[mid] + side * (self.trail.half_width[mid] + off) * normal
            if not self.planner.free(via):
                continue
            waypoints = [xy, self.trail.points[anchor], via, self.trail.points[end]]
            path = self.planner.plan(waypoints, fallback=self.rescue)
            if path is not None and len(path) > 4:
                self.path, self.path_index = path, 0
                self.detours += 1
                self.next_detour = self.t + self._draw_detour_wait()
                return

    def _free_trail_point(self, start: int) -> int | None:
        """The first trail point from index ``start`` on (within ``DETOUR_SEARCH_M``) where the
        robot fits (the tight grid is free): a detour's legs along the trail may use that grid
        where a hazard eating into the trail's side leaves no room for the clearance."""
        n = len(self.trail.points)
        for k in range(start, start + round(DETOUR_SEARCH_M / TRAIL_SPACING_M)):
            if self.rescue.free(self.trail.points[k % n]):
                return k % n
        return None

    def _rejoin(self, xy: np.ndarray, i: int) -> None:
        """Off the plan: a new path to the trail a few metres ahead (the first point there where
        the robot fits), on the tighter grid if the detour grid has none (the trail-following
        pursuit would cut across anything)."""
        self.rejoins += 1
        self.path_index = 0
        goals = [self._free_trail_point(i + round(m / TRAIL_SPACING_M)) for m in REJOIN_AHEAD_M]
        for planner in (self.planner, self.rescue):
            for goal in dict.fromkeys(g for g in goals if g is not None):
                self.path = planner.plan([xy, self.trail.points[goal]])
                if self.path is not None:
                    return

    def _path_step(self, xy: np.ndarray, yaw: float, v: float) -> float | None:
        """Yaw rate towards the detour path ahead; None (and the detour over) at its end."""
        assert self.path is not None
        window = self.path[self.path_index : self.path_index + 40]
        self.path_index += int(np.argmin(np.sum((window - xy) ** 2, axis=1)))
        lookahead = round(max(0.8, 0.5 + 0.6 * v) / TRAIL_SPACING_M)  # tight: bends are close
        if self.path_index + 2 >= len(self.path):
            self.path = None
            self.v = min(self.v, 0.6)  # back on the trail: settle onto it before speeding up
            return None
        goal = self.path[min(self.path_index + lookahead, len(self.path) - 1)]
        d = goal - xy
        error = float(np.angle(np.exp(1j * (np.arctan2(d[1], d[0]) - yaw))))
        # a skid-steer turns on the spot: slow down for a sharp turn instead of circling wide
        self.v = min(self.v, max(0.1, DETOUR_SPEED_MPS * float(np.cos(min(abs(error), 1.45)))))
        return HEADING_GAIN * error

    def _draw_stop_wait(self) -> float:
        rate = self.cfg.stops_per_minute / 60.0
        return float(self.rng.exponential(1 / rate)) if rate > 0 else np.inf

    def max_offset(self, i: int) -> float:
        """Largest lateral offset that keeps the chassis on the trail surface with the margin."""
        limit = (
            self.trail.half_width[i] - self.trail.edge_noise_m - self.cfg.margin_m - HALF_DIAGONAL_M
        )
        return max(0.0, float(limit))

    def offset_bounds(self, i: int) -> tuple[float, float]:
        """(right, left) limits of the lateral offset at trail point ``i``: the trail surface's
        (:meth:`max_offset`), narrowed over the next ``ROOM_AHEAD_M`` where a hazard eats into a
        side, so the driver keeps to the clear side of a puddle at the edge as a person does."""
        n = len(self.trail.points)
        ahead = self.room[(i + np.arange(round(ROOM_AHEAD_M / TRAIL_SPACING_M))) % n].min(axis=0)
        keep = self.cfg.margin_m + HALF_DIAGONAL_M
        bound = self.max_offset(i)
        left, right = min(bound, ahead[0] - keep), min(bound, ahead[1] - keep)
        if left < -right:  # narrower than the chassis with its margin: the middle of what's there
            mid = 0.5 * (left - right)
            return mid, mid
        return -right, left

    def _update_noise(self, i: int) -> None:
        cfg, dt = self.cfg, self.dt
        tau = max(cfg.lateral_tau_s, dt)
        self.offset += (
            -self.offset * dt / tau
            + cfg.lateral_sigma_m * np.sqrt(2 * dt / tau) * self.rng.normal()
        )
        low, high = self.offset_bounds(i)
        self.offset = float(np.clip(self.offset, low, high))
        self.steer_noise += (
            -self.steer_noise * dt / 1.0 + cfg.steer_noise * np.sqrt(2 * dt) * self.rng.normal()
        )

    def _target_speed(self, i: int) -> float:
        if self.t >= self.next_cruise_change:
            self.cruise = draw(self.rng, self.cfg.speed_mps)
            self.next_cruise_change = self.t + float(self.rng.uniform(5, 15))
        if self.t >= self.next_stop:
            self.stop_until = self.t + draw(self.rng, self.cfg.stop_s)
            self.next_stop = self.stop_until + self._draw_stop_wait()
        if self.t < self.stop_until:
            return 0.0
        n = len(self.trail.points)
        ahead = self.trail.points[(i + np.array([0, 8, 16])) % n]
        heading = np.diff(ahead, axis=0)
        (ax, ay), (bx, by) = heading
        turn = np.arctan2(ax * by - ay * bx, ax * bx + ay * by)
        curvature = abs(turn) / (8 * TRAIL_SPACING_M)
        return float(min(self.cruise, np.sqrt(MAX_LATERAL_ACCEL / max(curvature, 1e-6))))

    def _pursue(self, xy: np.ndarray, yaw: float, i: int, offset: float, v: float) -> float:
        lookahead = max(1.2, 0.8 + 1.0 * v)
        j = (i + round(lookahead / TRAIL_SPACING_M)) % len(self.trail.points)
        tangent = self.trail.tangent(j)
        goal = self.trail.points[j] + offset * np.array([-tangent[1], tangent[0]])
        return _pursuit(xy, yaw, goal, v)

    def _safe(self, xy: np.ndarray, yaw: float, v: float, omega: float) -> bool:
        """Roll the unicycle 1.5 s ahead and check the footprint on the material map."""
        for _ in range(6):
            yaw += omega * 0.25
            xy = xy + max(v, 0.5) * 0.25 * np.array([np.cos(yaw), np.sin(yaw)])
            if not on_traversable(self.layout, footprint_points(xy, yaw)):
                return False
        return True

    def command(self, T_world_base: np.ndarray) -> Command:
        """The next command for the base pose; advances the driver's clock by ``dt``."""
        xy, yaw = T_world_base[:2, 3], _yaw(T_world_base)
        i = self.trail.nearest(xy, self.index, window=80 if self.path is None else 400)
        self.index = i
        self._update_noise(i)
        target = self._target_speed(i)
        if self.path is not None:  # off the trail: slower, its bends are not the trail's
            target = min(target, DETOUR_SPEED_MPS)
        step = MAX_ACCEL * self.dt
        self.v = float(np.clip(target, self.v - step, self.v + step))
        if self.path is None and self.t >= self.next_detour and self.v > 0.2:
            self._start_detour(xy, i)
        omega = float(np.clip(self._steer(xy, yaw, i), -MAX_OMEGA, MAX_OMEGA))
        self.t += self.dt
        if self.v < 0.05:
            return Command(0.0, 0.0)
        return self._guarded(xy, yaw, Command(self.v, omega))

    def _guarded(self, xy: np.ndarray, yaw: float, cmd: Command) -> Command:
        """The last line of the guarantee: the first of the command, a slower one, a turn on
        the spot either way or standing still whose footprint stays on traversable ground over
        the next ``GUARD_S`` (counted in ``guarded`` when it is not the command itself)."""
        options = [cmd, Command(cmd.v * 0.5, cmd.omega), Command(0.0, cmd.omega)]
        options += [Command(0.0, -cmd.omega), Command(0.0, 0.0)]
        margin = GUARD_MARGIN_M if self.standing < STANDING_TICKS else 0.0
        for k, option in enumerate(options):
            if k == len(options) - 1 or self._footprint_clear(xy, yaw, option, margin):
                self.guarded += k > 0
                # turning on the spot is no way on either: it counts as standing
                self.standing = self.standing + 1 if k >= 2 else 0
                if k > 0:
                    self.v = option.v
                return option
        return options[-1]

    def _footprint_clear(
        self, xy: np.ndarray, yaw: float, cmd: Command, margin_m: float = GUARD_MARGIN_M
    ) -> bool:
        steps = 4
        dt = GUARD_S / steps
        for _ in range(steps):
            yaw += cmd.omega * dt
            xy = xy + cmd.v * dt * np.array([np.cos(yaw), np.sin(yaw)])
            if not on_traversable(self.layout, footprint_points(xy, yaw, 6, margin_m)):
                return False
        return True

    def _steer(self, xy: np.ndarray, yaw: float, i: int) -> float:
        """Yaw rate: along the detour if one is being driven, else along the trail.

        A detour path keeps the footprint clear of hazards and obstacles by construction
        (with ``clearance_m``); the driver stays within ``MAX_DEVIATION_M`` of it, planning a new
        way back to the trail when it drifts further. Off the trail without a way back it
        stands still (``held``) and plans again; it never cuts across to the trail."""
        if self.standing >= STANDING_TICKS and self.path is not None:
            self.path = None  # the guard keeps stopping this detour: give it up
            self.offset = 0.0
        elif self.standing >= STANDING_TICKS and self.path is None:
            self._rejoin(xy, i)  # stuck on the trail (between hazards at a bend): a way on
            self.standing = 0
        if self.path is None and self._off_trail(xy):
            self._rejoin(xy, i)
            if self.path is None:
                return self._hold()
        if self.path is not None:
            if self._deviation(xy) > MAX_DEVIATION_M:
                self._rejoin(xy, i)
            omega = self._path_step(xy, yaw, self.v) if self.path is not None else None
            if omega is not None:
                self.held = 0
                return omega
            if self._off_trail(xy):
                return self._hold()
        omega = self._pursue(xy, yaw, i, self.offset, self.v) + self.steer_noise
        if not self._safe(xy, yaw, self.v, omega):
            self.offset *= 0.5
            omega = self._pursue(xy, yaw, i, 0.0, self.v)
            if not self._safe(xy, yaw, self.v, omega):  # even the centre line: slow right down
                self.v = min(self.v, 0.3)
        return omega

    def _deviation(self, xy: np.ndarray) -> float:
        """Distance from the robot to the detour path near where it is on it."""
        assert self.path is not None
        near = self.path[self.path_index : self.path_index + 12]
        return float(np.sqrt(np.min(np.sum((near - xy) ** 2, axis=1))))

    def _hold(self) -> float:
        """Stand still this tick (no clear way ahead); counted in ``held``."""
        self.held += 1
        self.v = 0.0
        return 0.0

    def _off_trail(self, xy: np.ndarray) -> bool:
        """Beyond the trail surface (plus a metre): the trail pursuit must not start from here."""
        iy, ix = self.layout.texel_index(xy)
        return bool(self.layout.trail_distance[iy, ix] > self.trail.half_width.max() + 1.0)


def _pursuit(xy: np.ndarray, yaw: float, goal: np.ndarray, v: float) -> float:
    """Pure-pursuit yaw rate towards ``goal`` from pose (xy, yaw) at speed ``v``."""
    d = goal - xy
    local_y = -np.sin(yaw) * d[0] + np.cos(yaw) * d[1]
    dist2 = max(float(d @ d), 1e-6)
    return 2.0 * max(v, 0.3) * local_y / dist2


def _side_room(layout: Layout) -> np.ndarray:
    """(N, 2) metres of traversable ground from each trail point along its normal, to the left
    and to the right (up to the trail's half width plus a metre), at ``ROOM_STEP_M``."""
    trail = layout.trail
    n = len(trail.points)
    tangent = trail.tangent(np.arange(n))
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    steps = np.arange(0.0, float(trail.half_width.max()) + 1.0, ROOM_STEP_M)
    room = np.empty((n, 2))
    for k, side in enumerate((1.0, -1.0)):
        xy = trail.points[:, None, :] + side * steps[None, :, None] * normal[:, None, :]
        bad = ~_TRAVERSABLE[layout.material_at(xy)]
        room[:, k] = np.where(bad.any(axis=1), steps[bad.argmax(axis=1)], steps[-1])
    return room
