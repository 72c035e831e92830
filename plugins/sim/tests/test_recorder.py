"""Recording: every topic reads back with rosbags, consistent and deterministic."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from flint.core.errors import ConfigError
from flint.io.ros_convert import (
    camera_info_to_model,
    image_to_rgb,
    pose_to_matrix,
    tf_message_transforms,
)
from flint.io.rosbag2_writer import ros2_typestore
from flint_sim.messages import TOPICS
from flint_sim.ontology import CLASSES
from flint_sim.recorder import record

EXPECTED_TOPICS = {
    "/camera/image_raw",
    "/camera/camera_info",
    "/odom",
    "/tf",
    "/tf_static",
    "/cmd_vel",
    "/gt/semantic",
    "/gt/instance",
    "/gt/traversable",
    "/sim/hazard",
    "/sim/world",
}


def _read(path: Path) -> dict[str, list]:
    """Every message of every topic, deserialized: (log stamp, message) per topic."""
    out: dict[str, list] = {}
    with AnyReader([path], default_typestore=ros2_typestore()) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, reader.deserialize(raw, conn.msgtype)))
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, world_factory):
    from flint_sim.config import CameraConfig, RecordConfig

    cfg = RecordConfig(
        out=str(tmp_path_factory.mktemp("rec") / "bag"),
        seed=3,
        duration=2.0,
        world=world_factory(),
        camera=CameraConfig(width=160, height=85),
    )
    stats = record(cfg)
    return cfg, stats, _read(Path(cfg.out))


def test_every_topic_is_written_and_reads_back(recorded) -> None:
    cfg, stats, msgs = recorded
    assert set(msgs) == EXPECTED_TOPICS
    frames = int(cfg.duration * cfg.camera.rate_hz)
    for topic in (
        "/camera/image_raw",
        "/camera/camera_info",
        "/gt/semantic",
        "/gt/instance",
        "/gt/traversable",
    ):
        assert len(msgs[topic]) == frames, topic
    assert len(msgs["/odom"]) == len(msgs["/tf"]) == int(cfg.duration * cfg.physics.odom_hz)
    assert len(msgs["/cmd_vel"]) == int(cfg.duration * cfg.physics.control_hz)
    assert stats.frames == frames and stats.violations == 0 and stats.fps > 0


def test_camera_info_and_static_tf_are_the_rendering_camera(recorded, world_factory) -> None:
    from flint_sim.camera import intrinsics, mount
    from flint_sim.render import log_mounting
    from flint_sim.robot import BASE_HEIGHT_M
    from flint_sim.simulation import world_seed

    cfg, _, msgs = recorded
    model = camera_info_to_model(msgs["/camera/camera_info"][0][1])
    np.testing.assert_array_equal(model.K, intrinsics(cfg.camera).K)
    edges = {e.child_frame: e for _, e in tf_message_transforms(msgs["/tf_static"][0][1])}
    assert set(edges) == {"camera_optical_frame", "base_footprint"}
    edge = edges["camera_optical_frame"]
    assert edge.parent_frame == "base_link"
    drawn = log_mounting(cfg.camera, world_seed(cfg.seed, cfg.world.name))
    np.testing.assert_allclose(edge.matrix, mount(cfg.camera, BASE_HEIGHT_M, *drawn), atol=1e-12)
    footprint = edges["base_footprint"]
    assert footprint.parent_frame == "base_link"
    np.testing.assert_allclose(footprint.matrix[:3, 3], [0, 0, -BASE_HEIGHT_M], atol=1e-12)


def test_label_images_have_the_documented_encodings(recorded) -> None:
    _, _, msgs = recorded
    sem, inst, trav = (msgs[t][0][1] for t in ("/gt/semantic", "/gt/instance", "/gt/traversable"))
    assert (sem.encoding, inst.encoding, trav.encoding) == ("mono8", "mono16", "mono8")
    semantic = np.asarray(sem.data).reshape(sem.height, sem.width)
    traversable = np.asarray(trav.data).reshape(trav.height, trav.width)
    instance = np.asarray(inst.data).view("<u2").reshape(inst.height, inst.width)
    assert set(np.unique(traversable)) <= {0, 1, 255}
    assert semantic.max() < len(CLASSES) and instance.max() > 0
    rgb = image_to_rgb(msgs["/camera/image_raw"][0][1])
    assert rgb.shape == (*semantic.shape, 3)


def test_odometry_tf_and_stamps_agree(recorded) -> None:
    cfg, _, msgs = recorded
    for (stamp, odom), (_, tf) in zip(msgs["/odom"], msgs["/tf"], strict=True):
        ((tf_stamp, edge),) = tf_message_transforms(tf)
        assert tf_stamp == stamp and (edge.parent_frame, edge.child_frame) == ("odom", "base_link")
        np.testing.assert_allclose(pose_to_matrix(odom.pose.pose), edge.matrix, atol=1e-9)
    first = msgs["/odom"][0][0]
    assert first == cfg.start_stamp_s * 1_000_000_000
    last_xy = pose_to_matrix(msgs["/odom"][-1][1].pose.pose)[:2, 3]
    assert np.linalg.norm(last_xy - pose_to_matrix(msgs["/odom"][0][1].pose.pose)[:2, 3]) > 0.5


def test_world_metadata_names_seed_biome_and_ontology(recorded) -> None:
    cfg, _, msgs = recorded
    meta = json.loads(msgs[TOPICS.world][0][1].data)
    assert meta["seed"] == cfg.seed and meta["biome"] == "forest"
    assert meta["ontology"]["classes"]["6"]["name"] == "water"
    assert meta["ontology"]["classes"]["6"]["traversable"] == 0


def _raw(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with AnyReader([path], default_typestore=ros2_typestore()) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, bytes(raw)))
    return out


def test_same_seed_gives_byte_identical_frames_and_trajectory(tmp_path, record_config) -> None:
    record_config.duration = 0.5
    runs = []
    for name, seed in (("a", 3), ("b", 3), ("c", 4)):
        record_config.out, record_config.seed = str(tmp_path / name), seed
        record(record_config)
        runs.append(_raw(tmp_path / name))
    a, b, c = runs
    assert a == b  # every message of every topic, serialized bytes and stamps
    assert a["/camera/image_raw"][0] != c["/camera/image_raw"][0]
    assert a["/odom"][-1] != c["/odom"][-1]


def test_existing_output_is_refused_before_building_the_world(tmp_path, record_config) -> None:
    Path(record_config.out).mkdir()
    with pytest.raises(ConfigError, match="overwrite"):
        record(record_config)


def test_trajectory_only_recording_without_camera(tmp_path, record_config) -> None:
    record_config.render = False
    stats = record(record_config)
    msgs = _read(Path(record_config.out))
    assert stats.frames == 0 and "/camera/image_raw" not in msgs and "/odom" in msgs


def test_compressed_rgb_option_writes_jpeg(tmp_path, record_config) -> None:
    from flint.io.ros_convert import compressed_to_rgb

    record_config.duration, record_config.bag.compressed_rgb = 0.3, True
    record(record_config)
    msgs = _read(Path(record_config.out))
    assert "/camera/image_raw" not in msgs
    (_, msg), *_ = msgs["/camera/image_raw/compressed"]
    assert msg.format == "jpeg"
    assert compressed_to_rgb(msg).shape == (
        record_config.camera.height,
        record_config.camera.width,
        3,
    )
