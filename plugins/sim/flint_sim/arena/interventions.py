"""Interventions as the paper counts them (any disengagement), and whose fault each was.

The monitor checks every odometry tick: a collision (the chassis touches an obstacle), the
footprint on non-traversable ground, no progress along the route for ``stuck_s``, or farther
than ``course_m`` from the route. Each is classed **major** when the head called the hazard
traversable — a ground-truth non-drivable point under the footprint (or, for stuck and
off-course, on the next metres of the planned path) sat on a fused-costmap cell the planner was
allowed to cross — and **minor** otherwise (the estimate was right, or never made: the planner
or the controller could not resolve it).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from flint.core.navigation import RollingCostmap
from flint_sim.arena.truth import WorldTruth
from flint_sim.demonstrator import footprint_points

COLLISION, NON_TRAVERSABLE, STUCK, OFF_COURSE = (
    "collision",
    "non_traversable",
    "stuck",
    "off_course",
)
KINDS = (COLLISION, NON_TRAVERSABLE, STUCK, OFF_COURSE)
PATH_CHECK_M = 2.0
"""For stuck and off-course: how much of the planned path ahead is searched for the hazard."""
COLLISION_MARGIN_M = 0.25
"""For a collision: the footprint grown by this much finds the obstacle it touched."""


@dataclass
class Intervention:
    """One disengagement."""

    t_s: float
    """Simulation time (autonomous seconds since the start)."""
    x: float
    y: float
    kind: str
    what: str
    """What was hit or entered (``obstacle``, a material name), or ``""``."""
    major: bool
    route_s: float
    """Route progress (m) when it happened."""
    manual_m: float
    """Distance the operator drove by hand to hand back."""

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def yaw_of(T: np.ndarray) -> float:
    return float(np.arctan2(T[1, 0], T[0, 0]))


def hazards_under(truth: WorldTruth, T: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
    """Ground-truth non-drivable points ``(K, 2)`` of the footprint at pose ``T``."""
    pts = footprint_points(T[:2, 3], yaw_of(T), n=7, margin_m=margin_m)
    return pts[~truth.traversable(pts)]


def on_hazard(truth: WorldTruth, T: np.ndarray) -> bool:
    return bool(len(hazards_under(truth, T)))


def classify(
    kind: str,
    T: np.ndarray,
    path: np.ndarray | None,
    truth: WorldTruth,
    fused: RollingCostmap,
    lethal: int,
) -> tuple[bool, str]:
    """(major, what) of an intervention at pose ``T``."""
    margin = COLLISION_MARGIN_M if kind == COLLISION else 0.0
    points = hazards_under(truth, T, margin)
    if not len(points) and kind in (STUCK, OFF_COURSE) and path is not None and len(path) > 1:
        ahead = _path_ahead(path, T[:2, 3], PATH_CHECK_M)
        points = ahead[~truth.traversable(ahead)]
    if not len(points):
        return False, ""
    what = truth.what(points[0])
    # judge the head on whole cells: a hazard point counts where its costmap cell's centre is
    # a hazard too (the cell grid is coarser than the ground truth at a hazard's edge)
    points = points[~truth.traversable(fused.cell_centres(points))]
    if not len(points):
        return False, what
    cost = fused.cost_at(points)
    called_traversable = np.isfinite(cost) & (cost < lethal)
    if called_traversable.any():
        what = truth.what(points[int(np.argmax(called_traversable))])
    return bool(called_traversable.any()), what


def _path_ahead(path: np.ndarray, xy: np.ndarray, length_m: float) -> np.ndarray:
    """Points every 0.1 m along ``path`` from its point nearest ``xy``, for ``length_m``."""
    start = int(np.argmin(np.hypot(*(path - xy).T)))
    rest = path[start:]
    if len(rest) < 2:
        return rest
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(rest, axis=0).T))])
    q = np.arange(0.0, min(length_m, float(s[-1])) + 1e-9, 0.1)
    return np.column_stack([np.interp(q, s, rest[:, 0]), np.interp(q, s, rest[:, 1])])
