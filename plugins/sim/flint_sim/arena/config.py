"""The arena's options (light: ``flint arena --help`` imports no simulator)."""

from __future__ import annotations

from dataclasses import dataclass, field

ROUTES = ("trail", "waypoints")


@dataclass
class RouteConfig:
    """Which route the arena drives."""

    name: str = "trail"
    """``trail``: along the world's trail loop from the robot's start (laps when longer than
    the loop); ``waypoints``: the ``waypoints`` given, in world coordinates."""
    length_m: float = 200.0
    """Length of a ``trail`` route."""
    spacing_m: float = 10.0
    """Distance between the waypoints of a ``trail`` route (the planner's goals are these
    points, so wider spacing asks more of the costmap on a winding trail)."""
    waypoints: list[list[float]] = field(default_factory=list)
    """[[x, y], ...] world points of a ``waypoints`` route (at least two)."""


@dataclass
class InterventionRules:
    """When the simulated operator takes over, and how it hands back."""

    stuck_s: float = 5.0
    """No progress along the route (``progress_m``) for this long is stuck."""
    progress_m: float = 0.5
    """Route progress that counts as moving on."""
    course_m: float = 5.0
    """Farther than this from the route is leaving the course."""
    operator_m: float = 5.0
    """The operator drives back onto the route and this far along it, then re-engages."""
    operator_speed_mps: float = 0.8
    """The operator's speed: manual time is the distance driven by hand over it."""


@dataclass
class DriveConfig:
    """How the arena's robot drives and remembers."""

    speed_mps: float = 1.0
    """Cruise speed (the Husky A200's top speed)."""
    lookahead_m: float = 1.5
    """Pure pursuit's look-ahead distance."""
    max_omega: float = 1.0
    """Yaw-rate limit (rad/s)."""
    min_goal_m: float = 3.0
    """The planner's goal is the first waypoint at least this far ahead along the route."""
    window_m: float = 30.0
    """Side of the rolling odom costmap the planner plans on."""
    fuse_alpha: float = 0.5
    """Weight of a new look at a cell already seen (exponential moving average)."""
    latency_s: float = 0.0
    """A costmap reaches the planner this many simulated seconds after its frame."""
    measured_latency: bool = False
    """Add the perception's measured wall time per frame to ``latency_s`` (the machine's speed
    then changes the result)."""
    finish_m: float = 2.0
    """The route is done within this distance of its end."""
    max_time_s: float = 0.0
    """Give up after this much simulated time (0: three times the route at cruise speed, plus
    a minute)."""


@dataclass
class DrivenCost:
    """How the arena scores the driven path on each head's own costmaps (paper eq. 1)."""

    horizon_s: float = 4.0
    """The driven path from a frame: the next seconds of autonomous driving."""
    every: int = 5
    """Score every n-th frame."""
    alternatives: int = 100
    tie_weight: float = 0.5
