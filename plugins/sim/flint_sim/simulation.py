"""One simulated drive: a seeded world, the Husky, its camera and the demonstrator, on one clock.

``Simulation.run`` yields what a robot's sensors would publish, in time order: commands at the
control rate, odometry (with the hazard flag) at the odometry rate and camera frames with ground
truth at the camera rate. Everything derives from one seed through independent streams, so a
change to the driver does not reshuffle the world.
"""

from __future__ import annotations

import contextlib
import zlib
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import pybullet as p

from flint.core.errors import ConfigError
from flint_sim.config import CameraConfig, DriverConfig, PhysicsConfig, WorldConfig
from flint_sim.demonstrator import Command, Demonstrator, footprint_points, on_traversable
from flint_sim.ontology import CLASSES, C, as_metadata, lut
from flint_sim.render import CameraRig, RawFrame, Rendered, Shot, lighting_at, sun_lighting
from flint_sim.render_process import RenderPool, RenderProcessError, WorldSpec
from flint_sim.robot import BASE_HEIGHT_M, HUSKY_GEOMETRY, Husky
from flint_sim.scene import Scene, build_scene, quiet_stdout
from flint_sim.terrain import Layout, generate_layout

SETTLE_S = 0.5
SPAWN_MARGIN_M = 0.15
"""The robot starts on the trail where its chassis is this far from non-traversable ground..."""
SPAWN_RUNUP = 12
"""...and the driver may keep to the centre line for this many trail points (3 m) on."""
_SPEED_FACTOR = lut("speed_factor", np.float64)


@dataclass
class CmdSample:
    stamp_ns: int
    command: Command


@dataclass
class OdomSample:
    stamp_ns: int
    T_odom_base: np.ndarray
    linear: np.ndarray
    """Body-frame linear velocity (m/s)."""
    angular: np.ndarray
    """Body-frame angular velocity (rad/s)."""
    hazard: int
    """Class id of the hazardous ground under a wheel (mud, water, tall grass), 0 if none."""


@dataclass
class CameraSample:
    stamp_ns: int
    rendered: Rendered
    T_odom_base: np.ndarray


@dataclass(frozen=True)
class _Frame:
    """A camera frame asked for and not yet developed: when, from where, and the shot."""

    stamp_ns: int
    T_world_base: np.ndarray
    t_s: float
    speed_mps: float
    yaw_rate: float
    shot: Shot


Sample = CmdSample | OdomSample | CameraSample
Controller = Callable[[np.ndarray], Command]


def _divider(physics_hz: int, rate: float, what: str) -> int:
    div = physics_hz / rate if rate > 0 else 0.5
    if abs(div - round(div)) > 1e-9 or div < 1:
        raise ConfigError(f"{what} {rate} Hz must divide physics.physics_hz={physics_hz}")
    return round(div)


def world_seed(seed: int, biome: str) -> np.random.SeedSequence:
    """The seed sequence of one world: the seed salted by the biome's name, so the same seed in
    two biomes gives two different trails and drives (a zero-shot test is not a repaint).
    A negative seed is a ConfigError."""
    if int(seed) < 0:
        raise ConfigError(f"a world's seed must be 0 or more, got seed={seed}")
    return np.random.SeedSequence([int(seed), zlib.crc32(biome.encode())])


def hazard_under(layout: Layout, wheels_xy: np.ndarray) -> tuple[int, float]:
    """(hazard class or 0, speed factor) of the ground under the wheels: the worst wheel wins."""
    materials = layout.material_at(wheels_xy)
    factors = _SPEED_FACTOR[materials]
    worst = int(np.argmin(factors))
    factor = float(factors[worst])
    return (int(materials[worst]) if factor < 1.0 else 0), factor


class Simulation:
    """A world, a Husky on its trail and the demonstrator, advanced by :meth:`run`."""

    def __init__(
        self,
        world: WorldConfig,
        seed: int,
        *,
        camera: CameraConfig | None = None,
        physics: PhysicsConfig | None = None,
        driver: DriverConfig | None = None,
        start_stamp_ns: int = 0,
        controller: Controller | None = None,
        render_processes: int = 0,
    ) -> None:
        """``render_processes`` > 0: shoot the camera's frames in that many other processes, in
        turn, while this one drives on (``flint_sim.render_process``; with one, this process's
        frames byte for byte; with more, see ``RecordConfig.render_processes``). Only for a
        controller that does not look at the frames: :meth:`run` yields each one that many
        camera periods late."""
        self.world, self.seed = world, seed
        self.physics = physics or PhysicsConfig()
        self._renderer: RenderPool | None = None
        if render_processes > 0 and camera is not None:
            # started first, so that they build their copies of the world while this builds its own
            spec = WorldSpec(world, seed, camera, self.physics, driver or DriverConfig())
            self._renderer = RenderPool(spec, render_processes)
        try:
            self._build(world, seed, camera, driver, start_stamp_ns, controller)
        except BaseException:
            self.close()
            raise

    def _build(
        self,
        world: WorldConfig,
        seed: int,
        camera: CameraConfig | None,
        driver: DriverConfig | None,
        start_stamp_ns: int,
        controller: Controller | None,
    ) -> None:
        hz = self.physics.physics_hz
        self.control_div = _divider(hz, self.physics.control_hz, "control_hz")
        self.odom_div = _divider(hz, self.physics.odom_hz, "odom_hz")
        self.camera_div = _divider(hz, camera.rate_hz, "camera.rate_hz") if camera else 0
        streams = [np.random.default_rng(s) for s in world_seed(seed, world.name).spawn(4)]
        layout_rng, scene_rng, driver_rng, light_rng = streams
        self.layout = generate_layout(world, layout_rng)
        self.scene: Scene = build_scene(self.layout, world, scene_rng)
        p.setTimeStep(1.0 / self.physics.physics_hz, physicsClientId=self.scene.client)
        self.driver = Demonstrator(
            self.layout,
            driver or DriverConfig(),
            driver_rng,
            self.control_div / self.physics.physics_hz,
            [(o.xy, o.radius) for o in self.scene.obstacles],
        )
        self.robot = self._spawn_robot()
        self.controller: Controller = controller or self.driver.command
        """Maps the base pose to a command: the demonstrator, or a closed-loop planner."""
        self.rig: CameraRig | None = None
        if camera is not None:
            self.rig = CameraRig(
                camera, self.scene, world, self.robot.body, world_seed(seed, world.name)
            )
        self.light, self.light_phase = sun_lighting(world, light_rng)
        self.start_stamp_ns = start_stamp_ns
        self.tick = 0
        self.speed_factor, self.hazard = 1.0, 0
        self.violations = 0
        """Odometry ticks on which the footprint touched non-traversable ground."""
        self.collisions = 0
        """Odometry ticks on which the robot touched an obstacle."""
        self._settle()

    def _clear_start(self, i: int) -> int:
        """The first trail point from ``i`` on where the chassis stands ``SPAWN_MARGIN_M`` clear
        of non-traversable ground and may drive on along the centre line (a hazard across the
        trail may cover it at ``i``; obstacles stand off the trail surface)."""
        trail = self.layout.trail
        field = self.driver.clearance_field()
        n = len(trail.points)
        for k in range(i, i + n):
            t = trail.tangent(k % n)
            yaw = float(np.arctan2(t[1], t[0]))
            iy, ix = self.layout.texel_index(footprint_points(trail.points[k % n], yaw, n=12))
            ahead = [self.driver.offset_bounds((k + j) % n) for j in range(SPAWN_RUNUP)]
            if field[iy, ix].min() >= SPAWN_MARGIN_M and all(lo <= 0 <= hi for lo, hi in ahead):
                return k % n
        raise ConfigError(
            f"world {self.world.name!r}: no place on the trail where the robot stands clear of "
            "hazards; lower lane_hazards or edge_hazards"
        )

    def _spawn_robot(self) -> Husky:
        trail = self.layout.trail
        i = int(
            np.random.default_rng(world_seed(self.seed, self.world.name)).integers(
                0, len(trail.points)
            )
        )
        i = self._clear_start(i)
        xy = trail.points[i]
        t = trail.tangent(i)
        with quiet_stdout():
            robot = Husky(
                self.scene.client,
                xy,
                float(np.arctan2(t[1], t[0])),
                float(self.layout.height_at(xy)),
            )
        self.scene.register(robot.body, C.EGO, 0)
        return robot

    def teleport(self, xy: np.ndarray, yaw: float) -> None:
        """Place the robot at rest at ``xy`` (on the ground) facing ``yaw`` and let it settle."""
        z = float(self.layout.height_at(np.asarray(xy))) + 0.05
        quat = p.getQuaternionFromEuler([0, 0, yaw])
        p.resetBasePositionAndOrientation(
            self.robot.body,
            [float(xy[0]), float(xy[1]), z],
            quat,
            physicsClientId=self.scene.client,
        )
        p.resetBaseVelocity(
            self.robot.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.scene.client
        )
        self._settle()

    def _settle(self) -> None:
        for _ in range(int(SETTLE_S * self.physics.physics_hz)):
            p.stepSimulation(physicsClientId=self.scene.client)

    @property
    def time_s(self) -> float:
        return self.tick / self.physics.physics_hz

    @property
    def stamp_ns(self) -> int:
        return self.start_stamp_ns + self.tick * 1_000_000_000 // self.physics.physics_hz

    def run(self, duration_s: float, *, render: bool = True) -> Iterator[Sample]:
        """Advance ``duration_s`` of sim time, yielding samples in time order.

        With ``render=False`` the camera is skipped (fast driving, e.g. between preview shots).
        """
        end = self.tick + round(duration_s * self.physics.physics_hz)
        if render and self.rig is not None and self._renderer is not None:
            yield from self._run_beside(self._renderer, end)
            return
        while self.tick < end:
            yield from self._step(render and self.rig is not None)

    def _run_beside(self, renderer: RenderPool, end: int) -> Iterator[Sample]:
        """:meth:`run` with the frames shot by the render processes: while they shoot frames
        k to k+n-1, this process drives on to frame k+n; the samples after a frame wait for it,
        so everything comes in :meth:`run`'s order. Each tick is stepped before its samples are
        yielded: a caller that stops part-way leaves no tick half done (and reads the
        simulation's state ahead of the samples: it drives on past the frames in flight)."""
        frames: deque[tuple[_Frame, list[Sample]]] = deque()
        before: list[Sample] = []  # the samples before the first frame
        try:
            while self.tick < end:
                (frames[-1][1] if frames else before).extend(self._drive_samples())
                ready: list[Sample] = []
                if self.tick % self.camera_div == 0:
                    frame = self._frame()
                    renderer.submit(self.robot.state(), frame.shot)
                    frames.append((frame, []))
                    ready, before = before, []
                    if len(frames) > renderer.size:
                        ready += self._oldest(frames, renderer)
                self._advance()
                yield from ready
            yield from before
            while frames:
                yield from self._oldest(frames, renderer)
        finally:  # a caller that stops early leaves no frame in flight for the next run
            with contextlib.suppress(RenderProcessError):
                renderer.drain()

    def _oldest(
        self, frames: deque[tuple[_Frame, list[Sample]]], renderer: RenderPool
    ) -> list[Sample]:
        frame, after = frames.popleft()
        return [self._developed(frame, renderer.receive()), *after]

    def _step(self, render: bool) -> Iterator[Sample]:
        yield from self._drive_samples()
        if render and self.tick % self.camera_div == 0:
            yield self.render()
        self._advance()

    def _drive_samples(self) -> list[Sample]:
        """This tick's command and odometry, where due (the command first)."""
        out: list[Sample] = []
        if self.tick % self.control_div == 0:
            out.append(self._control())
        if self.tick % self.odom_div == 0:
            out.append(self._odometry())
        return out

    def _advance(self) -> None:
        p.stepSimulation(physicsClientId=self.scene.client)
        self.tick += 1

    def _control(self) -> CmdSample:
        T = self.robot.T_world_base()
        self.hazard, self.speed_factor = hazard_under(self.layout, self.robot.wheel_contacts_xy(T))
        cmd = self.controller(T)
        self.robot.drive(cmd.v, cmd.omega, self.speed_factor)
        return CmdSample(self.stamp_ns, cmd)

    def _odometry(self) -> OdomSample:
        T = self.robot.T_world_base()
        lin, ang = self.robot.body_twist()
        yaw = float(np.arctan2(T[1, 0], T[0, 0]))
        if not on_traversable(self.layout, footprint_points(T[:2, 3], yaw, n=5)):
            self.violations += 1
        if self._touching_obstacle():
            self.collisions += 1
        return OdomSample(self.stamp_ns, T, lin, ang, self.hazard)

    def _touching_obstacle(self) -> bool:
        contacts = p.getContactPoints(bodyA=self.robot.body, physicsClientId=self.scene.client)
        return any(c[2] != self.scene.terrain for c in contacts)

    def render(self) -> CameraSample:
        """Render the camera now (also usable between runs, e.g. for previews)."""
        if self.rig is None:
            raise ConfigError("this simulation has no camera; pass camera=CameraConfig(...)")
        frame = self._frame()
        return self._developed(frame, self.rig.shoot(frame.shot))

    def _frame(self) -> _Frame:
        """The camera frame due now: the robot's pose and twist, and the renderer's shot."""
        assert self.rig is not None
        T = self.robot.T_world_base()
        light = lighting_at(self.light, self.light_phase, self.time_s)
        lin, ang = self.robot.body_twist()
        shot = self.rig.shot(T, light)
        return _Frame(self.stamp_ns, T, self.time_s, float(lin[0]), float(ang[2]), shot)

    def _developed(self, frame: _Frame, raw: RawFrame) -> CameraSample:
        assert self.rig is not None
        rendered = self.rig.develop(
            raw,
            frame.shot,
            frame.T_world_base,
            t_s=frame.t_s,
            speed_mps=frame.speed_mps,
            yaw_rate=frame.yaw_rate,
        )
        return CameraSample(frame.stamp_ns, rendered, frame.T_world_base)

    def metadata(self) -> dict[str, object]:
        """World facts recorded with every log: seed, biome, ontology and trail length."""
        return {
            "seed": self.seed,
            "biome": self.world.name,
            "size_m": self.world.size_m,
            "trail_length_m": self.layout.trail.length,
            "obstacles": len(self.scene.obstacles),
            "odom_frame": "odom (the simulator's world frame: odometry is ground truth)",
            "ground_offset_m": BASE_HEIGHT_M,
            "robot_geometry": HUSKY_GEOMETRY.as_dict(),
            "ontology": as_metadata(),
            "classes": [c.name for c in CLASSES],
        }

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if hasattr(self, "scene"):
            self.scene.close()

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
