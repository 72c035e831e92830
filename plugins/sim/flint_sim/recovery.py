"""A way out for a demonstrator its guard has made stand: a short skid-steer manoeuvre (drive
straight, back up, turn on the spot) from where the robot is to a pose on the trail ahead,
aligned with it and clear by the guard's margin, found by A* over (x, y, heading).

The guard stops a robot that reaches a narrow gap between hazards at an angle: every move ahead
comes closer to a hazard than its margin allows, and a person would back up, turn and go on.
The search keeps the footprint's clearance (from non-traversable ground and the obstacles'
circles) at least ``floor`` in every pose it passes, on per-heading clearance maps: the local
clearance field eroded by the chassis rectangle at each of ``HEADINGS`` headings
(OpenCV ``erode``: a footprint's clearance is the least clearance under it).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import cv2
import numpy as np

from flint_sim.robot import FOOTPRINT_M

HEADINGS = 72
"""Heading bins of the search (5 degrees each)."""
STEP_M = 0.05
"""Length of one straight move of the search (forwards or back)."""
WINDOW_M = 3.0
"""The search stays within this distance of the robot (each axis)."""
MAX_EXPANSIONS = 60_000
"""The search gives up after expanding this many states."""
BACK_COST = 1.5
"""A metre backing up costs this much more than one forwards (people prefer to drive on)."""
TURN_COST_PER_RAD = 1.0
"""A radian turned on the spot costs as much as this many metres driven (the Husky turns on
the spot at about 0.3 rad/s, and drives a manoeuvre's stretches at up to 0.4 m/s)."""
SWITCH_COST = 0.2
"""Changing between driving, backing and turning costs this much (a manoeuvre of few moves)."""
TURN_SPARE_M = 0.03
"""A pose reached turning on the spot needs this much more clearance than the floor: a
skid-steer turning on the spot drifts (the simulated Husky by centimetres, traced on a
10-minute arid drive)."""
PREFERRED_M = 0.15
"""Each move costs ``CLEARANCE_COST`` times what its pose's clearance falls short of this:
the manoeuvre keeps away from bad ground where it can."""
CLEARANCE_COST = 0.5


def wrap_angle(a: float) -> float:
    """``a`` (radians) wrapped into (-pi, pi]."""
    return float(np.angle(np.exp(1j * a)))


@dataclass(frozen=True)
class Move:
    """One stretch of a manoeuvre: ``kind`` "forward", "back" or "turn", ending at the pose
    (x, y, yaw)."""

    kind: str
    x: float
    y: float
    yaw: float


def heading_kernels(texel_m: float, headings: int = HEADINGS) -> list[np.ndarray]:
    """Per heading, the texels (a uint8 mask centred on the robot) the chassis rectangle
    covers, grown by half a texel's diagonal so that no point of it is missed."""
    reach = 0.5 * float(np.hypot(*FOOTPRINT_M)) + texel_m
    r = int(np.ceil(reach / texel_m))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1] * texel_m
    grow = 0.5 * np.sqrt(2.0) * texel_m
    kernels = []
    for h in range(headings):
        yaw = 2 * np.pi * h / headings
        c, s = np.cos(yaw), np.sin(yaw)
        along, across = c * dx + s * dy, -s * dx + c * dy
        inside = (np.abs(along) <= 0.5 * FOOTPRINT_M[0] + grow) & (
            np.abs(across) <= 0.5 * FOOTPRINT_M[1] + grow
        )
        kernels.append(inside.astype(np.uint8))
    return kernels


class Recovery:
    """Plans manoeuvres on one layout's clearance map (metres, texel grid) and obstacles."""

    def __init__(
        self,
        clearance: np.ndarray,
        texel_m: float,
        size_m: float,
        obstacles_xy: np.ndarray,
        obstacles_radius: np.ndarray,
    ) -> None:
        self.clearance, self.texel_m, self.size_m = clearance, texel_m, size_m
        self.obstacles_xy, self.obstacles_radius = obstacles_xy, obstacles_radius
        self.kernels = heading_kernels(texel_m)

    def footprint_maps(self, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(HEADINGS, K, K) footprint clearance of the chassis at each texel of the window
        around ``centre`` and each heading, and the window's (x, y) origin: the texel centre
        of index (0, 0)."""
        t = self.texel_m
        pad = self.kernels[0].shape[0] // 2
        half = int(np.ceil(WINDOW_M / t)) + pad
        n = self.clearance.shape[0]
        cx, cy = (np.floor((centre + self.size_m / 2) / t)).astype(int)
        x0, y0 = cx - half, cy - half
        field = np.full((2 * half + 1, 2 * half + 1), -1.0, np.float32)  # off the map: bad
        ys, xs = (
            slice(max(0, y0), min(n, y0 + 2 * half + 1)),
            slice(max(0, x0), min(n, x0 + 2 * half + 1)),
        )
        field[ys.start - y0 : ys.stop - y0, xs.start - x0 : xs.stop - x0] = self.clearance[ys, xs]
        origin = (np.array([x0, y0]) + 0.5) * t - self.size_m / 2
        if len(self.obstacles_xy):
            iy, ix = np.mgrid[0 : field.shape[0], 0 : field.shape[1]]
            pts = origin + np.stack([ix, iy], axis=-1) * t
            near = (
                np.linalg.norm(self.obstacles_xy - centre, axis=1)
                < 2 * WINDOW_M + self.obstacles_radius
            )
            for c, r in zip(self.obstacles_xy[near], self.obstacles_radius[near], strict=True):
                field = np.minimum(field, (np.linalg.norm(pts - c, axis=-1) - r).astype(np.float32))
        maps = np.stack([cv2.erode(field, k, borderValue=-1.0) for k in self.kernels])
        return maps, origin

    def plan(
        self,
        xy: np.ndarray,
        yaw: float,
        goals: np.ndarray,
        goal_yaws: np.ndarray,
        keep: float,
        slack: float,
        min_floor: float,
        goal_clearance: float,
        goal_radius_m: float = 0.2,
        goal_yaw_tol: float = np.radians(10.0),
    ) -> tuple[list[Move], float] | None:
        """The cheapest manoeuvre from (xy, yaw) to within ``goal_radius_m`` of one of
        ``goals`` ((G, 2) trail points) heading within ``goal_yaw_tol`` of its ``goal_yaws``,
        with clearance ``goal_clearance`` there, through poses whose clearance is at least
        the floor: the lesser of ``keep`` and the start's on these maps, less ``slack``, and
        not under ``min_floor`` (nor a centimetre under the start's, where that is less);
        poses reached turning on the spot ``TURN_SPARE_M`` more. The manoeuvre and that floor; None where there is no
        manoeuvre in the window."""
        maps, origin = self.footprint_maps(xy)
        t = self.texel_m
        size = maps.shape[1]
        dtheta = 2 * np.pi / HEADINGS

        def clear(x: float, y: float, h: int) -> float:
            ix, iy = round((x - origin[0]) / t), round((y - origin[1]) / t)
            if not (0 <= ix < size and 0 <= iy < size):
                return -1.0
            return float(maps[h, iy, ix])

        def is_goal(x: float, y: float, h: int) -> bool:
            d = np.hypot(goals[:, 0] - x, goals[:, 1] - y)
            k = int(np.argmin(d))
            err = abs(wrap_angle(h * dtheta - goal_yaws[k]))
            return (
                d[k] <= goal_radius_m and err <= goal_yaw_tol and clear(x, y, h) >= goal_clearance
            )

        def heuristic(x: float, y: float) -> float:
            return float(np.min(np.hypot(goals[:, 0] - x, goals[:, 1] - y))) - goal_radius_m

        h0 = round(yaw / dtheta) % HEADINGS
        c0 = clear(float(xy[0]), float(xy[1]), h0)
        # never closer than now less the slack, nor under min_floor unless the robot is closer
        # already (then a centimetre less than now: backing out is still allowed)
        floor = max(min(min_floor, c0 - 0.01), min(keep, c0) - slack)
        start = (float(xy[0]), float(xy[1]), h0, "")
        key0 = (round(start[0] / STEP_M), round(start[1] / STEP_M), h0)
        best = {key0: 0.0}
        parents: dict[
            tuple[int, int, int], tuple[tuple[int, int, int] | None, tuple[float, float, int, str]]
        ] = {key0: (None, start)}
        heap = [(max(0.0, heuristic(start[0], start[1])), 0.0, key0)]
        expansions = 0
        while heap and expansions < MAX_EXPANSIONS:
            _, cost, key = heapq.heappop(heap)
            if cost > best.get(key, np.inf):
                continue
            expansions += 1
            x, y, h, last = parents[key][1]
            if is_goal(x, y, h):
                return _moves(parents, key, dtheta), floor
            for kind, step in (("forward", STEP_M), ("back", -STEP_M), ("left", 1), ("right", -1)):
                if kind in ("forward", "back"):
                    a = h * dtheta
                    nx, ny, nh = x + step * np.cos(a), y + step * np.sin(a), h
                    c = abs(step) * (BACK_COST if kind == "back" else 1.0)
                else:
                    nx, ny, nh = x, y, (h + int(step)) % HEADINGS
                    c = TURN_COST_PER_RAD * dtheta
                    kind = "turn"
                if last and kind != last:
                    c += SWITCH_COST
                room = clear(nx, ny, nh)
                if room < floor + (TURN_SPARE_M if kind == "turn" else 0.0):
                    continue
                c += CLEARANCE_COST * max(0.0, PREFERRED_M - room)
                nkey = (round(nx / STEP_M), round(ny / STEP_M), nh)
                if cost + c < best.get(nkey, np.inf):
                    best[nkey] = cost + c
                    parents[nkey] = (key, (nx, ny, nh, kind))
                    heapq.heappush(heap, (cost + c + max(0.0, heuristic(nx, ny)), cost + c, nkey))
        return None


def _moves(parents: dict, key: tuple[int, int, int], dtheta: float) -> list[Move]:
    """The manoeuvre ending at ``key``: its stretches of one kind each, in order."""
    states = []
    k: tuple[int, int, int] | None = key
    while k is not None:
        k, state = parents[k]
        states.append(state)
    states.reverse()
    moves: list[Move] = []
    for x, y, h, kind in states[1:]:
        move = Move(kind, x, y, wrap_angle(h * dtheta))
        if moves and moves[-1].kind == kind:
            moves[-1] = move
        else:
            moves.append(move)
    return moves
