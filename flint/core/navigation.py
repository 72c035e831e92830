"""What drives on a costmap: a rolling odom-frame costmap that fuses frames, and pure pursuit.

:class:`RollingCostmap` keeps a square window of the odom frame around the robot; each frame's
odom costmap (``costmap.frame=odom``: axis-aligned and snapped to the resolution) is blended
into it cell by cell, so ground the camera saw a moment ago stays known once it leaves the
view. :class:`PurePursuit` turns a path into a (v, ω) command for a differential-drive base.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flint.core.errors import ConfigError
from flint.core.ipm import UNKNOWN
from flint.core.types import Costmap


class RollingCostmap:
    """A ``size_m`` square window of fused costs around the robot, in one frame (odom).

    A cell seen for the first time takes the frame's cost; a cell seen again moves
    ``alpha`` of the way to it (an exponential moving average: the newest, nearest look counts
    most, one flickering patch does not flip a cell). The window recentres on the robot when it
    has moved a quarter of the window away from the centre; cells that leave it are forgotten.
    """

    def __init__(
        self, size_m: float, resolution: float, *, frame_id: str = "odom", alpha: float = 0.5
    ) -> None:
        if size_m <= 0 or resolution <= 0 or not 0 < alpha <= 1:
            raise ConfigError(
                f"rolling costmap needs size_m > 0, resolution > 0 and alpha in (0, 1], got "
                f"{size_m}, {resolution}, {alpha}"
            )
        self.resolution, self.frame_id, self.alpha = resolution, frame_id, alpha
        self.cells = int(np.ceil(size_m / resolution))
        self._cost = np.full((self.cells, self.cells), np.nan, dtype=np.float32)
        self._origin: tuple[int, int] | None = None
        """(col, row) index of the window's cell (0, 0) on the frame's global grid."""

    def _index(self, value: float) -> int:
        return int(np.floor(value / self.resolution + 1e-6))

    def recentre(self, xy: np.ndarray) -> None:
        """Keep ``xy`` within a quarter window of the centre, moving the window if needed."""
        cx, cy = self._index(float(xy[0])), self._index(float(xy[1]))
        half = self.cells // 2
        if self._origin is not None:
            ox, oy = self._origin
            if max(abs(cx - (ox + half)), abs(cy - (oy + half))) <= self.cells // 4:
                return
        new = (cx - half, cy - half)
        moved = np.full_like(self._cost, np.nan)
        if self._origin is not None:
            dx, dy = new[0] - self._origin[0], new[1] - self._origin[1]
            n = self.cells
            src_x, dst_x = slice(max(dx, 0), n + min(dx, 0)), slice(max(-dx, 0), n - max(dx, 0))
            src_y, dst_y = slice(max(dy, 0), n + min(dy, 0)), slice(max(-dy, 0), n - max(dy, 0))
            if abs(dx) < n and abs(dy) < n:
                moved[dst_y, dst_x] = self._cost[src_y, src_x]
        self._cost, self._origin = moved, new

    def fuse(self, costmap: Costmap, robot_xy: np.ndarray) -> None:
        """Blend one frame's costmap in (recentring on ``robot_xy`` first)."""
        if costmap.frame_id != self.frame_id or abs(costmap.origin_yaw) > 1e-9:
            raise ConfigError(
                f"the rolling costmap fuses axis-aligned {self.frame_id!r} grids, got a "
                f"{costmap.frame_id!r} one (costmap.frame=odom)"
            )
        if abs(costmap.resolution - self.resolution) > 1e-9:
            raise ConfigError(
                f"costmap resolution {costmap.resolution} differs from the rolling costmap's "
                f"{self.resolution}"
            )
        self.recentre(robot_xy)
        assert self._origin is not None
        gx, gy = self._index(costmap.origin_xyz[0]), self._index(costmap.origin_xyz[1])
        x0, y0 = gx - self._origin[0], gy - self._origin[1]
        h, w = costmap.data.shape
        wx = slice(max(x0, 0), min(x0 + w, self.cells))
        wy = slice(max(y0, 0), min(y0 + h, self.cells))
        if wx.start >= wx.stop or wy.start >= wy.stop:
            return
        new = costmap.data[wy.start - y0 : wy.stop - y0, wx.start - x0 : wx.stop - x0]
        seen = new != UNKNOWN
        old = self._cost[wy, wx]
        blended = np.where(np.isnan(old), new, old + self.alpha * (new - old))
        self._cost[wy, wx] = np.where(seen, blended, old)

    def costmap(self, stamp_ns: int = 0) -> Costmap:
        """The fused window as an OccupancyGrid-style costmap (-1 where never seen)."""
        if self._origin is None:
            raise ConfigError("the rolling costmap has not been given a position yet")
        data = np.where(np.isnan(self._cost), UNKNOWN, np.rint(self._cost)).astype(np.int8)
        origin = (self._origin[0] * self.resolution, self._origin[1] * self.resolution, 0.0)
        return Costmap(data, self.resolution, origin, 0.0, self.frame_id, stamp_ns)

    def cell_centres(self, xy: np.ndarray) -> np.ndarray:
        """Centres ``(N, 2)`` of the cells holding points ``(N, 2)``."""
        pts = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        return (np.floor(pts / self.resolution + 1e-6) + 0.5) * self.resolution

    def cost_at(self, xy: np.ndarray) -> np.ndarray:
        """Fused cost (0..100, NaN unknown or outside the window) at points ``(N, 2)``."""
        pts = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        out = np.full(len(pts), np.nan)
        if self._origin is None:
            return out
        cols = np.floor(pts[:, 0] / self.resolution + 1e-6).astype(int) - self._origin[0]
        rows = np.floor(pts[:, 1] / self.resolution + 1e-6).astype(int) - self._origin[1]
        inside = (cols >= 0) & (cols < self.cells) & (rows >= 0) & (rows < self.cells)
        out[inside] = self._cost[rows[inside], cols[inside]]
        return out


@dataclass
class PurePursuit:
    """Pure pursuit for a differential-drive base: steer on the arc through a point ahead."""

    lookahead_m: float = 1.5
    """Distance ahead on the path of the point steered at."""
    speed_mps: float = 1.0
    """Cruise speed on a straight path."""
    max_omega: float = 1.0
    """Yaw-rate limit (rad/s); the speed drops to keep the arc when it binds."""
    goal_tolerance_m: float = 0.3
    """Closer than this to the path's end, the robot stops."""

    def __post_init__(self) -> None:
        if self.lookahead_m <= 0 or self.speed_mps <= 0 or self.max_omega <= 0:
            raise ConfigError(
                "pure pursuit needs lookahead_m, speed_mps and max_omega > 0, got "
                f"{self.lookahead_m}, {self.speed_mps}, {self.max_omega}"
            )

    def command(self, T_odom_base: np.ndarray, path: np.ndarray | None) -> tuple[float, float]:
        """(v, ω) towards ``path`` ((N, 2) in the pose's frame); (0, 0) without one."""
        if path is None or len(path) == 0:
            return 0.0, 0.0
        xy = T_odom_base[:2, 3]
        if float(np.hypot(*(path[-1] - xy))) < self.goal_tolerance_m:
            return 0.0, 0.0
        target = self._target(xy, path)
        yaw = float(np.arctan2(T_odom_base[1, 0], T_odom_base[0, 0]))
        dx, dy = target - xy
        c, s = np.cos(yaw), np.sin(yaw)
        fx, fy = c * dx + s * dy, -s * dx + c * dy
        alpha = float(np.arctan2(fy, fx))
        if abs(alpha) > np.pi / 2:  # behind: turn on the spot first
            return 0.0, float(np.copysign(self.max_omega, alpha))
        dist = max(float(np.hypot(fx, fy)), 1e-6)
        curvature = 2.0 * np.sin(alpha) / dist
        v = self.speed_mps * max(0.3, float(np.cos(alpha)))
        if abs(v * curvature) > self.max_omega:
            v = self.max_omega / abs(curvature)
        return float(v), float(v * curvature)

    def _target(self, xy: np.ndarray, path: np.ndarray) -> np.ndarray:
        nearest = int(np.argmin(np.hypot(*(path - xy).T)))
        ahead = np.hypot(*(path[nearest:] - xy).T)
        beyond = np.flatnonzero(ahead >= self.lookahead_m)
        return np.asarray(path[nearest + int(beyond[0])] if len(beyond) else path[-1])
