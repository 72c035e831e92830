"""One arena run: one head drives one route through one seeded world.

Everything happens on the simulator's clock. Each camera frame goes through perception before the
simulation advances (lock-step); its costmap is fused into a rolling odom costmap (at once, or
after ``latency_s`` of simulated time, or after the perception's own measured wall time), the
planner plans from the robot to the next waypoint on the fused map, and pure pursuit follows
the plan at the control rate. The monitor stops the robot at every intervention and the
operator hands it back further along the route.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from flint.core.driven_cost import SKIP_UNKNOWN, driven_cost_percentile
from flint.core.interfaces import Planner
from flint.core.navigation import PurePursuit, RollingCostmap
from flint.core.types import Costmap
from flint_sim.arena.config import DriveConfig, DrivenCost, InterventionRules, RouteConfig
from flint_sim.arena.interventions import (
    COLLISION,
    NON_TRAVERSABLE,
    OFF_COURSE,
    STUCK,
    Intervention,
    classify,
    hazards_under,
)
from flint_sim.arena.perception import Perception
from flint_sim.arena.route import Route, build_route, check_route
from flint_sim.arena.truth import OBSTACLE, WorldTruth
from flint_sim.config import CameraConfig, PhysicsConfig, WorldConfig
from flint_sim.demonstrator import Command
from flint_sim.robot import FOOTPRINT_M
from flint_sim.simulation import CameraSample, OdomSample, Simulation
from flint_sim.source import camera_frame

HALF_WIDTH_M = FOOTPRINT_M[1] / 2


@dataclass
class EpisodeSetup:
    """Everything one run needs besides the perception and the planner."""

    world: WorldConfig
    seed: int
    route: RouteConfig
    camera: CameraConfig
    physics: PhysicsConfig
    drive: DriveConfig
    rules: InterventionRules
    driven_cost: DrivenCost
    lethal: int
    """The planner's lethal cost: a head "calls a cell traversable" below it."""


@dataclass
class EpisodeResult:
    """What one run did (turned into the arena's metrics by :mod:`flint_sim.arena.metrics`)."""

    head: str
    role: str
    seed: int
    route: Route
    track: np.ndarray
    """(K, 4) odometry: time (s), x, y, stretch index (0 until the first intervention, …)."""
    interventions: list[Intervention]
    completed: bool
    progress_m: float
    auto_s: float
    frames: int
    perception_ms: list[float]
    percentiles: list[float]
    wall_s: float
    manual_s: float = 0.0
    manual_m: float = 0.0
    background: tuple[np.ndarray, list[float]] = field(
        default_factory=lambda: (np.zeros((1, 1, 3)), [0.0, 1.0, 0.0, 1.0])
    )
    """A top-down picture of the ground truth around the route, and its extent (m)."""


def prepare_world(setup: EpisodeSetup) -> tuple[Simulation, Route, WorldTruth]:
    """Build the world and the route and check the route fits, before anything drives."""
    sim = Simulation(setup.world, setup.seed, camera=setup.camera, physics=setup.physics)
    truth = WorldTruth(sim.layout, sim.scene.obstacles)
    start = sim.robot.T_world_base()[:2, 3]
    route = build_route(setup.route, sim.layout, start)
    where = f"world {setup.world.name} seed {setup.seed}"
    try:
        check_route(route, truth, where, HALF_WIDTH_M)
    except BaseException:
        sim.close()
        raise
    return sim, route, truth


class Episode:
    """The state of one run while the simulator drives it."""

    def __init__(
        self,
        setup: EpisodeSetup,
        perception: Perception,
        planner: Planner,
        progress: Callable[[float, int, float], None] | None = None,
    ) -> None:
        self.setup, self.perception, self.planner = setup, perception, planner
        self.progress = progress
        d = setup.drive
        self.pursuit = PurePursuit(d.lookahead_m, d.speed_mps, d.max_omega)
        self.path: np.ndarray | None = None
        self.pending: list[tuple[float, Costmap]] = []
        self.scored: list[tuple[float, np.ndarray, Costmap, int]] = []
        self.percentiles: list[float] = []
        self.track = np.empty((4096, 4))
        """Odometry rows (time, x, y, stretch); the first ``self.rows`` are filled."""
        self.rows = 0
        self.interventions: list[Intervention] = []
        self.perception_ms: list[float] = []
        self.s = self.best_s = self.best_t = 0.0
        self.stretch = 0
        self.manual_m = 0.0

    # --- the run ---------------------------------------------------------------------------

    def run(self) -> EpisodeResult:
        t0 = time.perf_counter()
        sim, route, truth = prepare_world(self.setup)
        self.sim, self.route, self.truth = sim, route, truth
        self.perception.bind(truth)
        self.rolling = RollingCostmap(
            self.setup.drive.window_m,
            self.perception.grid.resolution,
            alpha=self.setup.drive.fuse_alpha,
        )
        sim.controller = self._control
        try:
            sim.teleport(route.point_at(0.0), route.heading_at(0.0))
            completed = self._drive(sim, route)
        finally:
            sim.close()
        self._score_pending(force=True)
        rules = self.setup.rules
        return EpisodeResult(
            head=self.perception.name,
            role=self.perception.role,
            seed=self.setup.seed,
            route=route,
            track=self.track[: self.rows].copy(),
            interventions=self.interventions,
            completed=completed,
            progress_m=min(self.s, route.length),
            auto_s=sim.time_s,
            frames=len(self.perception_ms),
            perception_ms=self.perception_ms,
            percentiles=self.percentiles,
            wall_s=time.perf_counter() - t0,
            manual_s=self.manual_m / rules.operator_speed_mps,
            manual_m=self.manual_m,
            background=truth.top_down(route.waypoints),
        )

    def _drive(self, sim: Simulation, route: Route) -> bool:
        d = self.setup.drive
        limit = d.max_time_s or 3.0 * route.length / d.speed_mps + 60.0
        seq = 0
        assert sim.rig is not None
        for sample in sim.run(limit):
            now = sim.time_s
            self._apply_pending(now)
            if isinstance(sample, OdomSample):
                if self._odometry(sample.T_odom_base, now):
                    return True
            elif isinstance(sample, CameraSample):
                frame = camera_frame(sample, sim.rig, seq)
                seq += 1
                w0 = time.perf_counter()
                costmap = self.perception.costmap(frame)
                wall = time.perf_counter() - w0
                self.perception_ms.append(1000.0 * wall)
                delay = d.latency_s + (wall if d.measured_latency else 0.0)
                self.pending.append((now + delay, costmap))
                self._apply_pending(now)
                if seq % self.setup.driven_cost.every == 1 or self.setup.driven_cost.every == 1:
                    self.scored.append((now, sample.T_odom_base, costmap, self.stretch))
        return False

    def _control(self, T: np.ndarray) -> Command:
        v, omega = self.pursuit.command(T, self.path)
        return Command(v, omega)

    # --- perception and planning -----------------------------------------------------------

    def _apply_pending(self, now: float) -> None:
        ready = [c for t, c in self.pending if t <= now + 1e-9]
        if not ready:
            return
        self.pending = [(t, c) for t, c in self.pending if t > now + 1e-9]
        xy = self.sim.robot.T_world_base()[:2, 3]
        for costmap in ready:
            self.rolling.fuse(costmap, xy)
        self._replan(xy)

    def _replan(self, xy: np.ndarray) -> None:
        route = self.route
        ahead = np.flatnonzero(route.s >= self.s + self.setup.drive.min_goal_m)
        goal = route.waypoints[int(ahead[0])] if len(ahead) else route.waypoints[-1]
        self.rolling.recentre(xy)
        self.path = self.planner.plan(self.rolling.costmap(), xy, goal)

    # --- monitoring ------------------------------------------------------------------------

    def _odometry(self, T: np.ndarray, now: float) -> bool:
        """Record the pose and check it; True when the route is done."""
        xy = T[:2, 3]
        if self.rows == len(self.track):
            self.track = np.concatenate([self.track, np.empty_like(self.track)])
        self.track[self.rows] = (now, xy[0], xy[1], self.stretch)
        self.rows += 1
        self.s, off = self.route.project(xy, self.s)
        if self.progress is not None:
            self.progress(self.s, len(self.interventions), self.route.length)
        if self.s >= self.route.length - self.setup.drive.finish_m:
            return True
        if self.s > self.best_s + self.setup.rules.progress_m:
            self.best_s, self.best_t = self.s, now
        kind = self._check(T, off, now)
        if kind:
            self._intervene(kind, T, now)
        self._score_pending()
        return False

    def _check(self, T: np.ndarray, off_course_m: float, now: float) -> str:
        rules = self.setup.rules
        if self._touching_obstacle():
            return COLLISION
        hazards = hazards_under(self.truth, T)
        if len(hazards):
            return COLLISION if self.truth.what(hazards[0]) == OBSTACLE else NON_TRAVERSABLE
        if off_course_m > rules.course_m:
            return OFF_COURSE
        if now - self.best_t > rules.stuck_s:
            return STUCK
        return ""

    def _touching_obstacle(self) -> bool:
        sim = self.sim
        contacts = p.getContactPoints(bodyA=sim.robot.body, physicsClientId=sim.scene.client)
        return any(c[2] != sim.scene.terrain for c in contacts)

    def _intervene(self, kind: str, T: np.ndarray, now: float) -> None:
        major, what = classify(kind, T, self.path, self.truth, self.rolling, self.setup.lethal)
        route, rules = self.route, self.setup.rules
        back = float(np.hypot(*(route.point_at(self.s) - T[:2, 3])))
        resume = self._resume_point(min(self.s + rules.operator_m, route.length))
        manual = back + max(resume - self.s, 0.0)
        self.interventions.append(
            Intervention(
                round(now, 3), float(T[0, 3]), float(T[1, 3]), kind, what, major, self.s, manual
            )
        )
        self.manual_m += manual
        self.stretch += 1
        self.sim.teleport(route.point_at(resume), route.heading_at(resume))
        self.s = self.best_s = resume
        self.best_t = now
        self.pending.clear()
        self._replan(self.sim.robot.T_world_base()[:2, 3])

    def _resume_point(self, s: float) -> float:
        """The first route point from ``s`` on where the robot stands clear of hazards."""
        drivable = self.truth.drivable(HALF_WIDTH_M + 0.1)
        while s < self.route.length:
            (r, c) = self.truth.cells_of(self.route.point_at(s))[0]
            if drivable[r, c]:
                return s
            s += 0.5
        return self.route.length

    # --- driven cost -----------------------------------------------------------------------

    def _score_pending(self, force: bool = False) -> None:
        """Score the frames whose driven path is complete (horizon passed or stretch ended)."""
        if not self.scored:
            return
        dc = self.setup.driven_cost
        track = self.track[: self.rows]
        now = float(track[-1, 0]) if self.rows else 0.0
        keep = []
        for t, T, costmap, stretch in self.scored:
            if not force and now < t + dc.horizon_s and stretch == self.stretch:
                keep.append((t, T, costmap, stretch))
                continue
            lo, hi = np.searchsorted(track[:, 0], [t, t + dc.horizon_s + 1e-9])
            window = track[lo:hi]
            driven = window[window[:, 3] == stretch, 1:3]
            if len(driven) < 2:
                continue
            self.percentiles.append(
                driven_cost_percentile(
                    costmap,
                    driven,
                    T,
                    dc.alternatives,
                    rng=len(self.percentiles),
                    unknown=SKIP_UNKNOWN,
                    tie_weight=dc.tie_weight,
                )
            )
        self.scored = keep
