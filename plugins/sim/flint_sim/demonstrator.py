"""A scripted driver that collects data like a person would: mostly on the trail, with
detours over drivable ground beside it, varying speed, occasional stops, and a guard that never
lets the footprint leave drivable ground.

On the trail it steers by pure pursuit towards a point ahead on the centre line shifted by a
slowly wandering lateral offset, bounded so the chassis stays on the trail surface. Every so
often (``detours_per_minute``) it leaves: a minimum-cost path (:mod:`flint_sim.detour`) from where
it is, through a waypoint several metres to the side, back to the trail further on, over
traversable ground only (verge, grass, gravel, leaf litter) and clear of obstacles; drifted off
it, the driver heads back to the trail (or, with ``resume_detours``, back onto the path a few
metres on, keeping the rest of the detour). Before each
command a short rollout of the footprint is checked against the material map; on the trail the
driver falls back to the centre line, on a detour it heads back to the trail. Last, a footprint
guard replaces any command that would bring the footprint, with a margin, onto non-traversable
ground or an obstacle; a robot it has held moves only in ways that bring it no closer to them.
A robot the guard has made stand (at the mouth of a narrow gap between hazards, at an angle,
say) gets a manoeuvre out (:mod:`flint_sim.recovery`): backing up, turning on the spot and
driving on to a pose on the trail ahead, aligned with it and clear by the guard's margin.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flint_sim.config import DriverConfig
from flint_sim.detour import DetourPlanner, clearance_map
from flint_sim.noise import draw
from flint_sim.ontology import TRAVERSABLE, lut
from flint_sim.recovery import Move, Recovery, wrap_angle
from flint_sim.robot import FOOTPRINT_M
from flint_sim.terrain import MIN_LANE_M, TRAIL_SPACING_M, Layout

MAX_ACCEL = 0.8
MAX_OMEGA = 1.0
MAX_LATERAL_ACCEL = 0.6
DETOUR_SPEED_MPS = 1.2
HALF_DIAGONAL_M = 0.5 * float(np.hypot(*FOOTPRINT_M))
"""Half the chassis diagonal: how far a corner reaches from the base when it turns."""
REJOIN_AHEAD_M = (4.0, 8.0, 12.0, 2.0, 16.0)
"""Trail points (metres ahead of the nearest) tried in turn as the goal of a way back."""
REJOIN_BEHIND_M = (-8.0, -12.0)
"""...and behind, once the driver has stood ``STANDING_TICKS`` off the trail with no way ahead
(hazards lining the trail there: a 600 s meadow drive, seed 1, stood 108 s 6 m off the trail
with every goal ahead out of reach)."""
MAX_DEVIATION_M = 0.35
"""Furthest the driver lets itself drift from a detour path before planning anew."""
RESUME_AHEAD_M = (3.0, 6.0)
"""With ``resume_detours``, a driver drifted off a detour's path plans its way back onto the
path this far further along (tried in turn) and drives the rest of the detour from there; only
where neither can be reached does it head back to the trail."""
GUARD_S = 0.8
"""How far ahead the footprint guard checks each command."""
GUARD_MARGIN_M = 0.12
"""The guard's footprint is this much larger on every side (the robot's momentum)."""
GUARD_STEP_M = 0.05
"""The guard's rollout is sampled so that no point of the footprint moves further than this
between two checked poses (well within the margin)."""
STANDING_TICKS = 10
"""After this many ticks standing, the detour is given up (on the trail: a way on is planned)
and the guard holds the robot until it moves on with its footprint ``GUARD_MARGIN_M`` clear.
The margin is never dropped: meanwhile a move (the usual ones at ``HELD_MPS`` at most, or backing
up) must keep the footprint's clearance at least the lesser of ``GUARD_MARGIN_M`` and the
clearance it has now, all along a finely sampled rollout and with a turn's slip to spare
(:meth:`Demonstrator.keeps_clearance`)."""
HELD_MPS = 0.25
"""How fast a robot the guard holds may creep on or back up."""
SWEEP_STEP_M = 0.02
"""The held guard's rollout is sampled so finely that no point of the footprint moves further
than this between two checked poses (a corner turning on the spot included)."""
OUTLINE_STEP_M = 0.02
"""Spacing of the samples along the chassis outline whose clearance the guard checks."""
SLIP_MPS_PER_RADPS = 0.5
"""A skid-steer turning does not follow the unicycle: in the simulator the Husky's travel
strays from a turning command's arc by up to about this much (m/s) per rad/s of the command's
yaw rate (forwards or back; about 0.3 sideways), and by 0.02 m/s going straight. The held
guard asks this much more clearance of a turning move, growing over ``SLIP_S``."""
SLIP_S = 0.3
"""How long a command's slip carries the footprint before the next commands correct it (one
control tick, then the wheels' lag)."""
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
RECOVERY_FLOOR_M = 0.04
"""A manoeuvre out of a place where the guard made the robot stand (:mod:`flint_sim.recovery`)
keeps the footprint this far from bad ground and obstacles at least (a robot closer already:
a centimetre less than it is, so that it may still back out)."""
RECOVERY_SLACK_M = 0.03
"""...and gives up at most this much of the clearance the robot has (up to the guard's margin)."""
RECOVERY_GOAL_M = (0.75, 5.0)
"""A manoeuvre ends on the trail (or the detour) this far ahead, aligned with it and
``GUARD_MARGIN_M`` + ``RECOVERY_GOAL_SPARE_M`` clear."""
RECOVERY_GOAL_SPARE_M = 0.04
RECOVERY_RETRY_S = 2.0
"""After no manoeuvre was found, the driver looks again this much later."""
RECOVERY_DETOUR_TICKS = 30
"""On a detour the guard's robot stands this many ticks before a manoeuvre (meanwhile the
driver gives the detour up and plans its way back, which mostly frees it); on the trail
``STANDING_TICKS``."""
RECOVERY_MPS = 0.4
"""Fastest a manoeuvre drives or backs up (it slows down towards each stretch's end)."""
RECOVERY_TURN = 0.4
"""Fastest (rad/s) a manoeuvre turns on the spot."""
RECOVERY_DRIFT_M = 0.015
"""A manoeuvre whose robot comes this much closer to bad ground than planned is given up (and
planned anew from there)."""
RECOVERY_TIMEOUT_S = 60.0
"""A manoeuvre not done by then is given up."""
RECOVERY_LOOKAHEAD_S = 0.3
"""A manoeuvre's stretch stops where the pose this far ahead would break its floor."""
STALL_M = 0.3
STALL_S = 12.0
"""A robot that has not got ``STALL_M`` from where it was for this long (its drawn stops
aside) is stuck whatever the guard's count of standing ticks says, and a manoeuvre is planned:
the count restarts whenever the driver gives a detour up or plans a way back, and a 600 s arid
drive (seed 1) stood 400 s beside a bush with the guard holding it, its way back replanned
every 2 s and a manoeuvre never tried from where it could reach one."""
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


def footprint_outline(step_m: float = OUTLINE_STEP_M) -> np.ndarray:
    """(P, 2) body-frame samples of the chassis outline, corners included, at most ``step_m``
    apart, and a coarse grid inside it (for ground that fits between the sides)."""
    half = 0.5 * np.array(FOOTPRINT_M)
    corners = half * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    samples = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        n = int(np.ceil(np.linalg.norm(b - a) / step_m))
        samples.append(a + np.linspace(0.0, 1.0, n, endpoint=False)[:, None] * (b - a))
    gx, gy = np.meshgrid(np.linspace(-2 / 3, 2 / 3, 3) * half[0], [-half[1] / 2, half[1] / 2])
    return np.concatenate([*samples, np.stack([gx.ravel(), gy.ravel()], axis=1)])


_OUTLINE = footprint_outline()


def rollout(
    xy: np.ndarray, yaw: float, cmd: Command, seconds: float, step_m: float = SWEEP_STEP_M
) -> tuple[np.ndarray, np.ndarray]:
    """Poses ((S, 2) positions, (S,) yaws) of the unicycle driving ``cmd`` for ``seconds`` from
    (xy, yaw), the first the start, spaced so that no point of the footprint moves further than
    ``step_m`` between two (exact arcs, not Euler steps)."""
    sweep = (abs(cmd.v) + abs(cmd.omega) * HALF_DIAGONAL_M) * seconds
    t = np.linspace(0.0, seconds, max(2, int(np.ceil(sweep / step_m)) + 1))
    yaws = yaw + cmd.omega * t
    if abs(cmd.omega) > 1e-9:
        r = cmd.v / cmd.omega
        dx, dy = r * (np.sin(yaws) - np.sin(yaw)), r * (np.cos(yaw) - np.cos(yaws))
    else:
        dx, dy = cmd.v * t * np.cos(yaw), cmd.v * t * np.sin(yaw)
    return np.stack([xy[0] + dx, xy[1] + dy], axis=1), yaws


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
        self.room = side_room(layout)
        """(N, 2) drivable ground beside each trail point: metres to the left, to the right."""
        self.planner = DetourPlanner(
            layout, obstacles, HALF_DIAGONAL_M + GUARD_MARGIN_M, HALF_DIAGONAL_M + cfg.clearance_m
        )
        self.obstacle_xy = np.array([c for c, _ in obstacles], dtype=np.float64).reshape(-1, 2)
        self.obstacle_radius = np.array([r for _, r in obstacles], dtype=np.float64)
        """Obstacles' centres and radii (circles that may be larger than what collides: a
        log's is half its length), kept ``GUARD_MARGIN_M`` clear by the guard."""
        self._clearance: np.ndarray | None = None
        self.path: np.ndarray | None = None
        """The detour being driven ((N, 2) world points), None on the trail."""
        self.path_index = 0
        self.next_detour = self._draw_detour_wait()
        self.detours = 0
        """Detours started so far."""
        self.detour_tries = 0
        """Times a detour was due and looked for (``detours`` of them found a way)."""
        self.rejoins = 0
        """Times the driver left a detour's plan and planned its way back."""
        self.resumes = 0
        """Times the driver drifted off a detour's path and planned its way back onto it."""
        self.held = 0
        """Control ticks spent standing off the trail because no way back was found."""
        self.guarded = 0
        """Commands the footprint guard replaced (slower, turning on the spot, backing up,
        standing)."""
        self.held_guarded = 0
        """Commands the guard chose for a robot it held (:meth:`_held`)."""
        self.standing = 0
        """Consecutive ticks the guard has made the robot stand."""
        self.hemmed = False
        """The guard has held the robot (``STANDING_TICKS`` standing) and it has not moved on
        ``GUARD_MARGIN_M`` clear since: moves must keep their clearance (:meth:`_held`)."""
        self.recovery: Recovery | None = None
        self.manoeuvre: list[Move] | None = None
        """The recovery manoeuvre being driven (its stretches left), None otherwise."""
        self.manoeuvre_floor = 0.0
        self.manoeuvre_until = 0.0
        self.next_recovery = 0.0
        self.recoveries = 0
        """Manoeuvres planned out of a place where the guard made the robot stand."""
        self.stall_xy: np.ndarray | None = None
        self.stall_since = 0.0
        """Where the robot was ``STALL_M`` from last, and since when (:data:`STALL_S`)."""
        self.stalls = 0
        """Manoeuvres planned because the robot had stalled (``STALL_S``)."""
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
        side with the full clearance (a random order of sides and distances), back to the first
        such point about the drawn length on. When
        nothing is reachable (hazards lining the trail, say) it tries again ``DETOUR_RETRY_S``
        later, not a whole drawn wait later."""
        self.next_detour = self.t + DETOUR_RETRY_S
        self.detour_tries += 1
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
            path = self.planner.plan(waypoints)
            if path is not None and len(path) > 4:
                self.path, self.path_index = path, 0
                self.detours += 1
                self.next_detour = self.t + self._draw_detour_wait()
                return

    def _free_trail_point(self, start: int) -> int | None:
        """The first trail point from index ``start`` on (within ``DETOUR_SEARCH_M``) where the
        robot fits: a detour's legs along the trail may squeeze by where a hazard eating into
        the trail's side leaves no room for the clearance."""
        n = len(self.trail.points)
        for k in range(start, start + round(DETOUR_SEARCH_M / TRAIL_SPACING_M)):
            if self.planner.fits(self.trail.points[k % n]):
                return k % n
        return None

    def _rejoin(self, xy: np.ndarray, i: int) -> None:
        """Off the plan: a new path to the trail a few metres ahead (the first point there where
        the robot fits; the trail-following pursuit would cut across anything)."""
        self.rejoins += 1
        self.path_index = 0
        metres = REJOIN_AHEAD_M + (REJOIN_BEHIND_M if self.held >= STANDING_TICKS else ())
        goals = [self._free_trail_point(i + round(m / TRAIL_SPACING_M)) for m in metres]
        for goal in dict.fromkeys(g for g in goals if g is not None):
            self.path = self.planner.plan([xy, self.trail.points[goal]])
            if self.path is not None:
                return

    def _resume(self, xy: np.ndarray, i: int) -> None:
        """Drifted off the detour's path: a way back onto it ``RESUME_AHEAD_M`` further along,
        then the rest of it; where neither point can be reached, a way back to the trail."""
        assert self.path is not None
        for metres in RESUME_AHEAD_M:
            k = self.path_index + round(metres / TRAIL_SPACING_M)
            if k >= len(self.path) - 4:
                break
            leg = self.planner.plan([xy, self.path[k]])
            if leg is not None:
                self.path, self.path_index = np.vstack([leg, self.path[k + 1 :]]), 0
                self.resumes += 1
                return
        self._rejoin(xy, i)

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
        error = wrap_angle(float(np.arctan2(d[1], d[0])) - yaw)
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
        if left >= -right:
            return -right, left
        # Beside the hazard the trail surface with its margin is too narrow: the ground's own
        # room (the verge is traversable) bounds the offset, nearest the centre line it allows.
        left, right = ahead[0] - keep, ahead[1] - keep
        if left < -right:  # narrower than the chassis with its margin: the middle of what's there
            mid = 0.5 * (left - right)
            return mid, mid
        x = min(max(0.0, -right), left)
        return x, x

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
        # on a detour the driver first gives it up and plans a way back; a manoeuvre after that
        patience = STANDING_TICKS if self.path is None else RECOVERY_DETOUR_TICKS
        stalled = self._stalled(xy)
        stuck = self.manoeuvre is None and (self.standing >= patience or stalled)
        if stuck and self.t >= self.next_recovery:
            self._plan_recovery(xy, yaw, i)
            self.stalls += stalled and self.manoeuvre is not None
        if self.manoeuvre is not None:
            self.t += self.dt
            return self._manoeuvre_step(xy, yaw)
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

    def _stalled(self, xy: np.ndarray) -> bool:
        """Whether the robot has stayed within ``STALL_M`` of one place for ``STALL_S``, not
        counting a stop the driver drew (it restarts the clock)."""
        moved = self.stall_xy is None or float(np.linalg.norm(xy - self.stall_xy)) > STALL_M
        if moved or self.t < self.stop_until:
            self.stall_xy, self.stall_since = xy.copy(), self.t
        return self.t - self.stall_since >= STALL_S

    def _plan_recovery(self, xy: np.ndarray, yaw: float, i: int) -> None:
        """A manoeuvre (:class:`flint_sim.recovery.Recovery`) from here to the detour's path or
        the trail ahead, aligned with it and clear by more than the guard's margin, through
        poses no closer to bad ground than now (less ``RECOVERY_SLACK_M``, never under
        ``RECOVERY_FLOOR_M``); none found: the guard goes on holding, and it looks again
        ``RECOVERY_RETRY_S`` later."""
        self.next_recovery = self.t + RECOVERY_RETRY_S
        if self.path is None and self._off_trail(xy):
            self._rejoin(xy, i)  # the trail is out of a manoeuvre's reach: aim at the way back
            if self.path is None:
                return
        if self.recovery is None:
            self.recovery = Recovery(
                self.clearance_field(),
                self.layout.texel_m,
                self.layout.size_m,
                self.obstacle_xy,
                self.obstacle_radius,
            )
        lo, hi = (round(m / TRAIL_SPACING_M) for m in RECOVERY_GOAL_M)
        if self.path is not None:
            k = np.arange(self.path_index + lo, min(self.path_index + hi, len(self.path) - 1))
            goals = self.path[k] if len(k) else self.path[-1:]
            d = self.path[np.minimum(k + 1, len(self.path) - 1)] - self.path[np.maximum(k - 1, 0)]
            goal_yaws = np.arctan2(d[:, 1], d[:, 0]) if len(k) else np.array([yaw])
        else:
            k = (i + np.arange(lo, hi)) % len(self.trail.points)
            tangent = self.trail.tangent(k)
            goal_yaws = np.arctan2(tangent[:, 1], tangent[:, 0])
            # on the centre line, or where a hazard lies across it, the nearest the driver may
            # keep to it in the lane beside
            across = np.asarray((self.room[k] < 0).any(axis=1), dtype=bool)
            offset = np.array(
                [
                    np.clip(0.0, *self.offset_bounds(int(j))) if across[n] else 0.0
                    for n, j in enumerate(k)
                ]
            )
            goals = self.trail.points[k] + offset[:, None] * np.stack(
                [-tangent[:, 1], tangent[:, 0]], axis=1
            )
        now = float(self._clearance_at(xy, yaw).min())
        found = self.recovery.plan(
            xy,
            yaw,
            goals,
            goal_yaws,
            keep=min(now, GUARD_MARGIN_M),
            slack=RECOVERY_SLACK_M,
            min_floor=RECOVERY_FLOOR_M,
            goal_clearance=GUARD_MARGIN_M + RECOVERY_GOAL_SPARE_M,
        )
        if found and found[0]:
            self.manoeuvre, self.manoeuvre_floor = found
            self.manoeuvre_until = self.t + RECOVERY_TIMEOUT_S
            self.recoveries += 1

    def _manoeuvre_step(self, xy: np.ndarray, yaw: float) -> Command:
        """The next command of the manoeuvre: turn on the spot to a stretch's heading, or drive
        (back) to its end holding the heading, at ``RECOVERY_MPS`` at most. Given up (and the robot
        stands) where the footprint comes (or would within ``RECOVERY_LOOKAHEAD_S``) closer to
        bad ground than the manoeuvre's floor allows, or when it takes longer than
        ``RECOVERY_TIMEOUT_S``; done, the driver goes on from where the manoeuvre left it."""
        assert self.manoeuvre is not None
        floor = self.manoeuvre_floor - RECOVERY_DRIFT_M
        if self._clearance_at(xy, yaw).min() < floor or self.t > self.manoeuvre_until:
            return self._drop_manoeuvre()
        while self.manoeuvre:
            move = self.manoeuvre[0]
            error = wrap_angle(move.yaw - yaw)
            if move.kind == "turn":
                if abs(error) > np.radians(2.0):
                    omega = float(np.clip(2.0 * error, -RECOVERY_TURN, RECOVERY_TURN))
                    return Command(0.0, float(np.copysign(max(abs(omega), 0.2), omega)))
            else:
                sign = 1.0 if move.kind == "forward" else -1.0
                ahead = sign * float(
                    (np.array([move.x, move.y]) - xy) @ [np.cos(move.yaw), np.sin(move.yaw)]
                )
                if ahead > 0.02:
                    v = sign * float(np.clip(ahead, 0.1, RECOVERY_MPS))
                    # a turn on the spot drifts, so the stretch may not run where it was
                    # planned: stop short of where it would come under the floor
                    step = v * RECOVERY_LOOKAHEAD_S * np.array([np.cos(yaw), np.sin(yaw)])
                    if self._clearance_at(xy + step, yaw).min() < floor:
                        return self._drop_manoeuvre()
                    return Command(v, float(np.clip(2.0 * error, -0.3, 0.3)))
            self.manoeuvre.pop(0)
        # done: the guard starts afresh from here
        self.manoeuvre = None
        self.standing, self.hemmed, self.v, self.offset = 0, False, 0.0, 0.0
        return Command(0.0, 0.0)

    def _drop_manoeuvre(self) -> Command:
        """Off what was planned: stand, and plan again soon."""
        self.manoeuvre = None
        self.next_recovery = self.t + 0.5
        self.v = 0.0
        return Command(0.0, 0.0)

    def _guarded(self, xy: np.ndarray, yaw: float, cmd: Command) -> Command:
        """The last line of the guarantee: the first of the command, a slower one, a turn on
        the spot either way or standing still whose footprint, grown by ``GUARD_MARGIN_M``,
        stays on traversable ground and off the obstacles over the next ``GUARD_S`` (counted in
        ``guarded`` when it is not the command itself). Once the robot has stood
        ``STANDING_TICKS`` the margin may be what holds it (a hazard closer than that):
        :meth:`_held` decides instead, until the robot moves on ``GUARD_MARGIN_M`` clear."""
        if self.standing >= STANDING_TICKS or self.hemmed:
            return self._held(xy, yaw, cmd)
        options = [cmd, Command(cmd.v * 0.5, cmd.omega), Command(0.0, cmd.omega)]
        options += [Command(0.0, -cmd.omega), Command(0.0, 0.0)]
        for k, option in enumerate(options):
            if k == len(options) - 1 or self._footprint_clear(xy, yaw, option):
                return self._chose(options, k)
        return options[-1]

    def _held(self, xy: np.ndarray, yaw: float, cmd: Command) -> Command:
        """The guard of a robot it has held: the first of the command (at ``HELD_MPS`` at most),
        a slower one, turning on the spot towards the command's side, backing up (turning that
        way, straight), turning on the spot the other way, backing up turning the other way, or
        standing still, that :meth:`keeps_clearance`: no move brings the footprint closer to
        bad ground or an obstacle than it is, or than ``GUARD_MARGIN_M`` where it is further.
        It holds the robot (``hemmed``) until it moves on, not turning on the spot or backing,
        ``GUARD_MARGIN_M`` clear of bad ground."""
        w, back = cmd.omega, -HELD_MPS
        if cmd.v > HELD_MPS:  # it creeps: the rollout is all it has, no margin for momentum
            cmd = Command(HELD_MPS, w)
            self.v = HELD_MPS
        moves = [cmd, Command(cmd.v * 0.5, w), Command(0.0, w), Command(back, w)]
        moves += [Command(back, 0.0), Command(0.0, -w), Command(back, -w)]
        # without a turn in the command, "turning on the spot" is standing: not before backing up
        options = [*dict.fromkeys(m for m in moves if m.v or m.omega), Command(0.0, 0.0)]
        now = self._clearance_at(xy, yaw)
        self.held_guarded += 1
        for k, option in enumerate(options):
            if k == len(options) - 1 or self.keeps_clearance(xy, yaw, option, now):
                # held until it moves on with the margin to spare from the ground (the circles
                # of obstacles are rough: a held robot only never gets closer to them)
                self.hemmed = k >= 2 or bool(now[0] < GUARD_MARGIN_M)
                return self._chose(options, k)
        return options[-1]

    def _chose(self, options: list[Command], k: int) -> Command:
        """Option ``k`` of the guard's list: counted, and the driver's speed follows it."""
        self.guarded += k > 0
        # turning on the spot or backing up is no way on either: it counts as standing
        self.standing = self.standing + 1 if k >= 2 else 0
        if k > 0:
            self.v = max(options[k].v, 0.0)
        return options[k]

    def ground_clearance(self, xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """(S,) least signed distance (metres) of the footprint's outline at poses ((S, 2)
        positions, (S,) yaws) to non-traversable ground (:func:`clearance_map`; negative on
        it). At least ``m``: the footprint grown by ``m`` on every side (corners rounded) is
        clear of it, to within the sampling (``OUTLINE_STEP_M``) and the texel grid."""
        field = self.clearance_field()
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        bx, by = _OUTLINE[None, :, 0], _OUTLINE[None, :, 1]
        pts = np.stack([xy[:, :1] + c * bx - s * by, xy[:, 1:] + s * bx + c * by], axis=-1)
        iy, ix = self.layout.texel_index(pts)
        return field[iy, ix].min(axis=1).astype(np.float64)

    def clearance_field(self) -> np.ndarray:
        """:func:`clearance_map` of this layout, computed once."""
        if self._clearance is None:
            self._clearance = clearance_map(self.layout)
        return self._clearance

    def _clearance_at(self, xy: np.ndarray, yaw: float) -> np.ndarray:
        """(2,) :meth:`clearance` of the footprint at the one pose (xy, yaw)."""
        return self.clearance(xy[None, :], np.array([yaw]))[0]

    def clearance(self, xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """(S, 2) clearance (metres) of the footprint at poses ((S, 2) positions, (S,) yaws):
        :meth:`ground_clearance`, and the chassis rectangle's least signed distance to the
        obstacles' circles (exact, for those that could come within ``GUARD_MARGIN_M``; else
        ``inf``)."""
        out = np.full((len(xy), 2), np.inf)
        out[:, 0] = self.ground_clearance(xy, yaw)
        # obstacles further than this from the first pose are more than the margin clear
        reach = HALF_DIAGONAL_M + GUARD_MARGIN_M + float(np.linalg.norm(xy - xy[0], axis=1).max())
        near = np.linalg.norm(self.obstacle_xy - xy[0], axis=1) < reach + self.obstacle_radius
        if near.any():  # the rectangle's signed distance from each obstacle's centre
            c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
            d = self.obstacle_xy[near][None, :, :] - xy[:, None, :]
            along, across = c * d[..., 0] + s * d[..., 1], c * d[..., 1] - s * d[..., 0]
            out_x = np.abs(along) - 0.5 * FOOTPRINT_M[0]
            out_y = np.abs(across) - 0.5 * FOOTPRINT_M[1]
            outside = np.hypot(np.maximum(out_x, 0.0), np.maximum(out_y, 0.0))
            gap = outside + np.minimum(np.maximum(out_x, out_y), 0.0) - self.obstacle_radius[near]
            out[:, 1] = gap.min(axis=1)
        return out

    def keeps_clearance(self, xy: np.ndarray, yaw: float, cmd: Command, now: np.ndarray) -> bool:
        """Whether each of the footprint's clearances (:meth:`clearance`; ``now`` at the start)
        stays at least the lesser of ``GUARD_MARGIN_M`` and what it is now, over the next
        ``GUARD_S`` of ``cmd``, on a rollout sampled every ``SWEEP_STEP_M`` of the footprint's
        travel, with the slip a turn may add (``SLIP_MPS_PER_RADPS``) to spare: a move may keep
        its distance from bad ground or gain some, never lose any it does not have to spare."""
        poses, yaws = rollout(xy, yaw, cmd, GUARD_S)
        t = np.linspace(0.0, GUARD_S, len(yaws))[1:]  # the rollout's sample times
        slip = SLIP_MPS_PER_RADPS * abs(cmd.omega) * np.minimum(t, SLIP_S)
        kept = self.clearance(poses[1:], yaws[1:]) - slip[:, None]
        return bool(np.all(kept >= np.minimum(now, GUARD_MARGIN_M)))

    def _footprint_clear(self, xy: np.ndarray, yaw: float, cmd: Command) -> bool:
        """Whether the footprint grown by ``GUARD_MARGIN_M`` stays on traversable ground and
        off the obstacles' circles over the next ``GUARD_S`` of ``cmd`` (:meth:`clearance`), on
        a rollout sampled every ``GUARD_STEP_M`` of the footprint's travel (the guard of a
        robot it has not held)."""
        poses, yaws = rollout(xy, yaw, cmd, GUARD_S, GUARD_STEP_M)
        return bool(self.clearance(poses[1:], yaws[1:]).min() >= GUARD_MARGIN_M)

    def _steer(self, xy: np.ndarray, yaw: float, i: int) -> float:
        """Yaw rate: along the detour if one is being driven, else along the trail.

        A detour path keeps the footprint clear of hazards and obstacles by construction
        (with ``clearance_m``); the driver stays within ``MAX_DEVIATION_M`` of it, planning a new
        way back to the trail when it drifts further (with ``resume_detours``, back onto the
        path a few metres on: :meth:`_resume`). Off the trail without a way back it
        stands still (``held``) and plans again; it never cuts across to the trail."""
        if self.standing >= STANDING_TICKS and self.path is not None:
            self.path = None  # the guard keeps stopping this detour: give it up
            self.offset = 0.0
        elif self.standing >= STANDING_TICKS and self.path is None:
            self._rejoin(xy, i)  # stuck on the trail (between hazards at a bend): a way on
            if self.path is not None:  # none: the count goes on, so the held guard takes over
                self.standing = 0
        if self.path is None and self._off_trail(xy):
            self._rejoin(xy, i)
            if self.path is None:
                return self._hold()
        if self.path is not None:
            if self._deviation(xy) > MAX_DEVIATION_M:
                if self.cfg.resume_detours:
                    self._resume(xy, i)
                else:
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


def side_room(layout: Layout) -> np.ndarray:
    """(N, 2) metres of traversable ground from each trail point along its normal, to the left
    and to the right (up to the trail's half width plus a metre), at ``ROOM_STEP_M``.

    Where a hazard lies across the centre line (or leaves it a run narrower than
    ``MIN_LANE_M``), the room is that of the widest traversable run beside it (the lane): one of
    the two is then negative, e.g. (1.6, -0.3) for a lane from 0.3 m
    to 1.6 m on the left, so that the driver's offset bounds keep it in that lane."""
    trail = layout.trail
    n = len(trail.points)
    tangent = trail.tangent(np.arange(n))
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    steps = np.arange(0.0, float(trail.half_width.max()) + 1.0, ROOM_STEP_M)
    room = np.empty((n, 2))
    bad_sides = []
    for k, side in enumerate((1.0, -1.0)):
        xy = trail.points[:, None, :] + side * steps[None, :, None] * normal[:, None, :]
        bad = ~_TRAVERSABLE[layout.material_at(xy)]
        room[:, k] = np.where(bad.any(axis=1), steps[bad.argmax(axis=1)], steps[-1])
        bad_sides.append(bad)
    # the centre line blocked, or its run too narrow for the chassis: a run beside it, the one
    # the previous point's continues into (so the lane is one side all along), else the widest
    for p in np.nonzero(room.sum(axis=1) < MIN_LANE_M)[0]:
        prev = np.array([-room[p - 1, 1], room[p - 1, 0]])
        lane = _lane_room(bad_sides[0][p], bad_sides[1][p], steps, prev)
        if lane.sum() > room[p].sum():
            room[p] = lane
    return room


def _lane_room(
    bad_left: np.ndarray, bad_right: np.ndarray, steps: np.ndarray, prev: np.ndarray
) -> np.ndarray:
    """(left, right) room of a traversable run on a normal, in the convention of
    :func:`side_room` (the bad samples bounding the run; 0, 0 if none): the run overlapping the
    interval ``prev`` (low, high) the most, by at least the chassis' width, else the widest."""
    line = np.concatenate([bad_right[:0:-1], bad_left])  # from the right's far end to the left's
    pos = np.concatenate([-steps[:0:-1], steps])
    runs = []
    start = None
    for j, blocked in enumerate(np.append(line, True)):
        if not blocked and start is None:
            start = j
        elif blocked and start is not None:
            low = pos[start - 1] if start > 0 else pos[0]
            high = pos[j] if j < len(pos) else pos[-1]
            runs.append((low, high))
            start = None
    if not runs:
        return np.zeros(2)
    overlap = [min(high, prev[1]) - max(low, prev[0]) for low, high in runs]
    best = int(np.argmax(overlap))
    if overlap[best] < FOOTPRINT_M[1]:
        best = int(np.argmax([high - low for low, high in runs]))
    low, high = runs[best]
    return np.array([high, -low])
