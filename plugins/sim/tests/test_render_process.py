"""Frames shot in render processes: the recording's messages, their order, and failures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from flint.core.errors import ConfigError
from flint.io.ros_convert import image_to_rgb
from flint.io.rosbag2_writer import ros2_typestore
from flint_sim.config import RecordConfig
from flint_sim.recorder import record
from flint_sim.render_process import RenderProcessError
from flint_sim.simulation import CameraSample, Simulation


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    """Every message in the order the bag holds them: topic, stamp and serialized bytes."""
    with AnyReader([path], default_typestore=ros2_typestore()) as reader:
        return [(c.topic, stamp, bytes(raw)) for c, stamp, raw in reader.messages()]


def _recorded(cfg: RecordConfig, folder: Path, processes: int) -> list[tuple[str, int, bytes]]:
    cfg.out, cfg.render_processes = str(folder / f"n{processes}"), processes
    stats = record(cfg)
    assert stats.frames > 0
    return _messages(Path(cfg.out))


@pytest.fixture(scope="module")
def drives(tmp_path_factory, world_factory) -> dict[int, list[tuple[str, int, bytes]]]:
    """One 3 s drive recorded with the frames shot in-process, by one and by two processes."""
    from flint_sim.config import CameraConfig

    folder = tmp_path_factory.mktemp("render_process")
    cfg = RecordConfig(
        out="",
        seed=7,
        duration=3.0,
        world=world_factory(),
        camera=CameraConfig(width=160, height=85),
    )
    return {n: _recorded(cfg, folder, n) for n in (0, 1, 2)}


def test_one_render_process_records_this_process_s_bag_byte_for_byte(drives) -> None:
    assert len(drives[0]) > 100
    assert drives[1] == drives[0]  # every message, in the same order, with the same bytes


def test_two_render_processes_record_the_same_drive_and_labels(drives) -> None:
    ours, theirs = drives[0], drives[2]
    assert [(t, s) for t, s, _ in theirs] == [(t, s) for t, s, _ in ours]
    for (topic, _, a), (_, _, b) in zip(ours, theirs, strict=True):
        if topic != "/camera/image_raw":
            assert a == b, topic  # odometry, commands, ground truth: identical


def test_two_render_processes_change_a_colour_by_two_grey_levels_at_most(drives) -> None:
    images = []
    for run in (drives[0], drives[2]):
        msgs = [raw for t, _, raw in run if t == "/camera/image_raw"]
        store = ros2_typestore()
        images.append(
            [image_to_rgb(store.deserialize_cdr(m, "sensor_msgs/msg/Image")) for m in msgs]
        )
    for a, b in zip(*images, strict=True):
        assert np.abs(a.astype(int) - b.astype(int)).max() <= 2


def test_a_drive_stopped_early_leaves_no_frame_for_the_next(world_factory, camera) -> None:
    """A caller that stops iterating between frames: the frames in flight are dropped (the
    simulation has driven on past them), and the next run's frames are those of the pose they
    are stamped with: the labels of a simulation that drove as far unseen and shoots its own."""
    with Simulation(world_factory(), 5, camera=camera, render_processes=1) as sim:
        run = sim.run(2.0)
        seen = 0
        for sample in run:
            seen += isinstance(sample, CameraSample)
            if seen == 3:
                break
        run.close()
        assert sim._renderer is not None and sim._renderer.in_flight == 0
        ticks = sim.tick
        theirs = [s for s in sim.run(1.0) if isinstance(s, CameraSample)]
    with Simulation(world_factory(), 5, camera=camera) as ref:
        list(ref.run(ticks / ref.physics.physics_hz, render=False))
        assert ref.tick == ticks
        ours = [s for s in ref.run(1.0) if isinstance(s, CameraSample)]
    assert [s.stamp_ns for s in theirs] == [s.stamp_ns for s in ours] and len(ours) == 10
    for a, b in zip(ours, theirs, strict=True):
        assert np.array_equal(a.rendered.semantic, b.rendered.semantic)
        assert np.array_equal(a.rendered.instance, b.rendered.instance)


def test_a_dead_render_process_is_a_clear_error(world_factory, camera) -> None:
    with Simulation(world_factory(), 5, camera=camera, render_processes=1) as sim:
        assert sim._renderer is not None
        sim._renderer._processes[0]._process.kill()
        with pytest.raises(RenderProcessError, match="render_processes=0"):
            list(sim.run(1.0))


def test_a_render_process_that_cannot_build_its_world_says_why(world_factory, camera) -> None:
    from flint_sim.render_process import RenderPool, WorldSpec
    from flint_sim.robot import RobotState

    spec = WorldSpec(world_factory(), 5, camera, physics="not a config", driver=None)  # type: ignore[arg-type]
    pool = RenderPool(spec, 1)
    try:
        pool.submit(RobotState((0, 0, 0), (0, 0, 0, 1), (0, 0, 0, 0)), None)  # type: ignore[arg-type]
        with pytest.raises(RenderProcessError, match=r"(?s)failed:.*Traceback"):
            pool.receive()
    finally:
        pool.close()


def test_negative_render_processes_is_refused() -> None:
    with pytest.raises(ConfigError, match="render_processes >= 0"):
        RecordConfig(out="x", render_processes=-1)


def test_a_pool_closed_while_its_processes_build_their_worlds_stops_them(camera) -> None:
    import time

    from flint_sim.config import DriverConfig, PhysicsConfig, load_biome
    from flint_sim.render_process import CLOSE_S, RenderPool, WorldSpec

    spec = WorldSpec(load_biome("forest"), 1, camera, PhysicsConfig(), DriverConfig())
    pool = RenderPool(spec, 2)  # a full-size world: seconds to build
    processes = [p._process for p in pool._processes]
    start = time.perf_counter()
    pool.close()
    assert time.perf_counter() - start < 2 * CLOSE_S + 1.0
    assert all(p.poll() is not None for p in processes)
