"""Routes: polylines of waypoints the arena drives along, and the checks a world must pass.

A route is built before any simulation starts and checked against the world's ground truth:
every waypoint inside the world, on drivable ground, and all of them reachable from the first
over drivable ground (one connected region of the ground-truth map, grown by the robot's
half-width), so a failed run means the head failed, never the route.
"""

from __future__ import annotations

import cv2
import numpy as np

from flint.core.errors import ConfigError
from flint_sim.arena.config import ROUTES, RouteConfig
from flint_sim.arena.truth import WorldTruth
from flint_sim.terrain import TRAIL_SPACING_M, Layout

WORLD_MARGIN_M = 2.0
"""Waypoints must stay this far inside the world's edge (the camera looks past them)."""
LANE_KEEP_M = 0.7
"""A trail route's waypoint closer than this to bad ground moves to the middle of its lane (the
trail's drivable middle is at least this wide on each side where no hazard lies across it)."""


class Route:
    """A polyline through waypoints with arc length, projection and sampling."""

    def __init__(self, name: str, waypoints: np.ndarray) -> None:
        pts = np.asarray(waypoints, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ConfigError(f"route {name}: needs at least two [x, y] waypoints, got {pts.shape}")
        seg = np.hypot(*np.diff(pts, axis=0).T)
        keep = np.concatenate([[True], seg > 1e-6])
        self.name, self.waypoints = name, pts[keep]
        self.s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.waypoints, axis=0).T))])

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def point_at(self, s: float) -> np.ndarray:
        s = float(np.clip(s, 0.0, self.length))
        return np.array([np.interp(s, self.s, self.waypoints[:, i]) for i in (0, 1)])

    def heading_at(self, s: float) -> float:
        i = int(np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2))
        d = self.waypoints[i + 1] - self.waypoints[i]
        return float(np.arctan2(d[1], d[0]))

    def project(self, xy: np.ndarray, near_s: float, window_m: float = 20.0) -> tuple[float, float]:
        """(arc length, distance) of the route point nearest ``xy`` among the segments within
        ``window_m`` of ``near_s`` (so a route that laps is followed lap by lap)."""
        lo = max(int(np.searchsorted(self.s, near_s - window_m)) - 1, 0)
        hi = min(int(np.searchsorted(self.s, near_s + window_m)) + 1, len(self.s) - 1)
        a, b = self.waypoints[lo:hi], self.waypoints[lo + 1 : hi + 1]
        d = b - a
        t = np.clip(np.sum((xy - a) * d, axis=1) / np.maximum(np.sum(d * d, axis=1), 1e-12), 0, 1)
        foot = a + t[:, None] * d
        dist = np.hypot(*(foot - xy).T)
        k = int(np.argmin(dist))
        return float(self.s[lo + k] + t[k] * (self.s[lo + k + 1] - self.s[lo + k])), float(dist[k])


def trail_route(layout: Layout, start_xy: np.ndarray, cfg: RouteConfig) -> Route:
    """The trail's centre line from the point nearest ``start_xy``, in the loop's direction
    (through the lane where a hazard lies across it)."""
    if cfg.length_m <= 0 or cfg.spacing_m <= 0:
        raise ConfigError(
            f"route.length_m and route.spacing_m must be > 0, got {cfg.length_m}, {cfg.spacing_m}"
        )
    trail = layout.trail
    start = trail.nearest(start_xy)
    step = max(round(cfg.spacing_m / TRAIL_SPACING_M), 1)
    count = int(np.ceil(cfg.length_m / (step * TRAIL_SPACING_M)))
    idx = (start + step * np.arange(count + 1)) % len(trail.points)
    return Route("trail", _in_lanes(layout, idx))


def _in_lanes(layout: Layout, idx: np.ndarray) -> np.ndarray:
    """Trail points ``idx``, each moved to the middle of the lane beside a hazard that lies
    across or close beside the centre line there (``WorldConfig.lane_hazards``); elsewhere
    the centre line."""
    from flint_sim.demonstrator import side_room

    trail = layout.trail
    points = trail.points[idx].copy()
    room = side_room(layout)[idx]
    moved = room.min(axis=1) < LANE_KEEP_M  # a hazard at or close beside the centre line
    tangent = trail.tangent(idx[moved])
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    points[moved] += normal * (0.5 * (room[moved, 0] - room[moved, 1]))[:, None]
    return points


def build_route(cfg: RouteConfig, layout: Layout, start_xy: np.ndarray) -> Route:
    if cfg.name == "trail":
        return trail_route(layout, start_xy, cfg)
    if cfg.name == "waypoints":
        if len(cfg.waypoints) < 2:
            raise ConfigError(
                "route=waypoints needs route.waypoints=[[x1,y1],[x2,y2],...] (world metres)"
            )
        return Route("waypoints", np.asarray(cfg.waypoints, dtype=np.float64))
    raise ConfigError(f"unknown route {cfg.name!r}: choose one of {', '.join(ROUTES)}")


def check_route(route: Route, truth: WorldTruth, where: str, half_width_m: float) -> None:
    """Refuse a route the world cannot host, naming the first waypoint that fails."""
    half = truth.size_m / 2 - WORLD_MARGIN_M
    for k, (x, y) in enumerate(route.waypoints):
        if abs(x) > half or abs(y) > half:
            raise ConfigError(
                f"route {route.name}: waypoint {k} ({x:.1f}, {y:.1f}) is outside the world "
                f"{where} (|x|, |y| <= {half:.1f} m)"
            )
    drivable = truth.drivable(half_width_m)
    cells = truth.cells_of(route.waypoints)
    bad = [k for k, (r, c) in enumerate(cells) if not drivable[r, c]]
    if bad:
        x, y = route.waypoints[bad[0]]
        raise ConfigError(
            f"{where} cannot host route {route.name}: waypoint {bad[0]} ({x:.1f}, {y:.1f}) is "
            "not on drivable ground (a hazard, an obstacle, or too close to one)"
        )
    _, regions = cv2.connectedComponents(drivable.astype(np.uint8), connectivity=8)
    first = regions[cells[0][0], cells[0][1]]
    apart = [k for k, (r, c) in enumerate(cells) if regions[r, c] != first]
    if apart:
        x, y = route.waypoints[apart[0]]
        raise ConfigError(
            f"{where} cannot host route {route.name}: waypoint {apart[0]} ({x:.1f}, {y:.1f}) "
            "cannot be reached from the start over drivable ground"
        )
