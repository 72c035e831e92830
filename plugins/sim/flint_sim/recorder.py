"""``flint sim record``: drive a world and write everything the robot sensed to a rosbag2.

Samples stream from the simulation straight into the bag writer, nothing is buffered, so memory
stays flat however long the recording. The run ends with a benchmark line (frames/s) and the
safety counters of the demonstrator (they should read zero).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from flint.core.errors import ConfigError
from flint_sim.config import RecordConfig
from flint_sim.messages import SimBag
from flint_sim.rellis_export import RellisExporter
from flint_sim.simulation import CameraSample, CmdSample, OdomSample, Simulation


@dataclass
class RecordStats:
    """What a recording wrote and how fast."""

    frames: int = 0
    odometry: int = 0
    commands: int = 0
    sim_s: float = 0.0
    wall_s: float = 0.0
    """Wall time of the recording loop (world generation excluded, see ``setup_s``)."""
    setup_s: float = 0.0
    """Wall time to generate and build the world."""
    camera_s: float = 0.0
    """Wall time spent simulating, rendering and labelling (everything but the bag), waiting
    for the render processes included."""
    write_s: float = 0.0
    """Wall time spent serialising and writing messages."""
    hazard_ticks: int = 0
    violations: int = 0
    collisions: int = 0
    rellis_frames: int = 0
    render_processes: int = 0
    """Processes that shot the frames (0: the recording's own)."""
    extra: dict[str, float] = field(default_factory=dict)

    @property
    def fps(self) -> float:
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0

    def summary(self, width: int | None = None) -> str:
        size = f" at {width} px width" if width else ""
        if self.render_processes:
            size += f", shot by {self.render_processes} render processes"
        return (
            f"recorded {self.sim_s:.1f} s of sim time: {self.frames} frames in {self.wall_s:.1f} s "
            f"wall = {self.fps:.2f} frames/s{size} (world setup {self.setup_s:.1f} s, "
            f"sim+render {self.camera_s:.1f} s, "
            f"bag {self.write_s:.1f} s); hazard ticks {self.hazard_ticks}, "
            f"non-traversable contacts {self.violations}, obstacle contacts {self.collisions}"
        )


def open_simulation(cfg: RecordConfig) -> Simulation:
    """The simulation a record config describes (no camera when ``render`` is false)."""
    return Simulation(
        cfg.world,
        cfg.seed,
        camera=cfg.camera if cfg.render else None,
        physics=cfg.physics,
        driver=cfg.driver,
        start_stamp_ns=cfg.start_stamp_s * 1_000_000_000,
        render_processes=cfg.render_processes if cfg.render else 0,
    )


def record(cfg: RecordConfig, progress: Callable[[RecordStats], None] | None = None) -> RecordStats:
    """Record ``cfg.duration`` seconds into ``cfg.out``; ``progress`` is called after each frame."""
    from flint.io.rosbag2_writer import BagWriter

    if Path(cfg.out).exists() and not cfg.overwrite:
        raise ConfigError(f"output {cfg.out} already exists; pass overwrite=true or another out=")
    # Before the bag is created, so that a refused export writes nothing.
    exporter = RellisExporter.maybe(
        cfg.rellis_out, cfg.rellis_every, cfg.overwrite, sequence=cfg.rellis_sequence
    )
    stats = RecordStats(render_processes=cfg.render_processes if cfg.render else 0)
    start = time.perf_counter()
    writer = BagWriter(cfg.out, cfg.bag.fmt, overwrite=cfg.overwrite, compress=cfg.bag.compress)
    with open_simulation(cfg) as sim, writer:
        stats.setup_s = time.perf_counter() - start
        start = time.perf_counter()
        bag = SimBag(writer, cfg.bag.compressed_rgb)
        T_bc = sim.rig.T_base_camera if sim.rig is not None else None
        bag.world(sim.metadata(), T_bc, sim.stamp_ns)
        t_cam = time.perf_counter()
        for sample in sim.run(cfg.duration):
            t0 = time.perf_counter()
            _write(bag, sample, stats, sim, exporter)
            stats.write_s += time.perf_counter() - t0
            stats.camera_s += t0 - t_cam
            if isinstance(sample, CameraSample) and progress is not None:
                progress(stats)
            t_cam = time.perf_counter()
        if exporter is not None:
            stats.rellis_frames = exporter.close()
        stats.sim_s, stats.violations, stats.collisions = sim.time_s, sim.violations, sim.collisions
    stats.wall_s = time.perf_counter() - start
    return stats


def _write(
    bag: SimBag,
    sample: object,
    stats: RecordStats,
    sim: Simulation,
    exporter: RellisExporter | None,
) -> None:
    if isinstance(sample, OdomSample):
        bag.odometry(
            sample.T_odom_base, sample.linear, sample.angular, sample.hazard, sample.stamp_ns
        )
        stats.odometry += 1
        stats.hazard_ticks += sample.hazard != 0
    elif isinstance(sample, CmdSample):
        bag.command(sample.command.v, sample.command.omega, sample.stamp_ns)
        stats.commands += 1
    elif isinstance(sample, CameraSample):
        r = sample.rendered
        assert sim.rig is not None
        gt = {"semantic": r.semantic, "instance": r.instance, "traversable": r.traversable}
        bag.camera(r.rgb, sim.rig.model, gt, sample.stamp_ns)
        stats.frames += 1
        if exporter is not None:
            exporter.offer(sample, sim.rig.model)
