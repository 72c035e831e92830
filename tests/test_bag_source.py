"""BagSource on real bags written by the tests: every input format, encoding and bad input."""

from __future__ import annotations

import dataclasses
import logging
import shutil

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from flint.core.errors import ConfigError, SourceError
from flint.core.types import Frame
from flint.io.bag_source import BagSource
from flint.io.rosbag2_writer import BagWriter


def _source(bag, **overrides) -> BagSource:
    return BagSource(BagSource.Config(**bag.source_options(**overrides)))


def _frames(bag, **overrides) -> tuple[list[Frame], BagSource]:
    source = _source(bag, **overrides)
    return list(source.frames()), source


def _assert_matches(frames, bag, indices, tolerance=0) -> None:
    assert [f.stamp_ns for f in frames] == [bag.stamps_ns[i] for i in indices]
    for frame, i in zip(frames, indices, strict=True):
        assert np.abs(frame.image.astype(int) - bag.images[i]).max() <= tolerance
        np.testing.assert_allclose(frame.T_base_camera, bag.T_base_camera, atol=1e-9)
        np.testing.assert_allclose(frame.T_odom_base, bag.true_pose(frame.stamp_ns), atol=1e-9)
        np.testing.assert_array_equal(frame.camera.K, bag.camera.K)
        assert frame.frame_id == "camera_optical"


def test_every_input_format(make_bag, input_format):
    bag = make_bag(input_format)
    frames, source = _frames(bag)
    _assert_matches(frames, bag, range(5))
    assert source.stats.delivered == 5 and not source.stats.skipped


@pytest.mark.parametrize("padding", [0, 3])
@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8", "mono8"])
def test_every_encoding(make_bag, encoding, padding):
    bag = make_bag(encoding=encoding, padding=padding, n_frames=2)
    frames, _ = _frames(bag)
    _assert_matches(frames, bag, range(2))


@pytest.mark.parametrize("fmt", ["ros1", "rosbag2-mcap"])
@pytest.mark.parametrize(("compressed", "tolerance"), [("png", 0), ("jpeg", 12)])
def test_compressed_images(make_bag, fmt, compressed, tolerance):
    bag = make_bag(fmt, compressed=compressed, n_frames=3)
    frames, _ = _frames(bag)
    _assert_matches(frames, bag, range(3), tolerance)


def test_pose_from_tf_when_no_odom_topic(make_bag):
    bag = make_bag(odom=False)
    frames, _ = _frames(bag, odom_topic="")
    _assert_matches(frames, bag, range(5))


def test_camera_mount_repeated_on_tf_counts_as_static(make_bag):
    bag = make_bag("ros1", tf_static=False, mount_on_tf=True)
    frames, _ = _frames(bag)  # the mount is published 0.1-1.4 s away from the images
    _assert_matches(frames, bag, range(5))


def test_max_frames(make_bag):
    frames, source = _frames(make_bag(), max_frames=2)
    assert len(frames) == 2 == source.stats.delivered


def test_every_nth_image_is_used_and_the_others_are_not_decoded(make_bag, monkeypatch):
    import flint.io.bag_source as bag_source

    decoded = []
    decode = bag_source._decode
    monkeypatch.setattr(bag_source, "_decode", lambda msg, c: decoded.append(1) or decode(msg, c))
    bag = make_bag()
    frames, source = _frames(bag, every=2)
    _assert_matches(frames, bag, [0, 2, 4])
    assert len(decoded) == 3 == source.stats.delivered
    with pytest.raises(ConfigError, match=r"source\.every must be 1 or more"):
        _source(bag, every=0)


def test_pose_is_interpolated_between_odometry_messages(make_bag):
    bag = make_bag(n_frames=2)
    frames, _ = _frames(bag)
    # odometry comes at image stamp -25 ms and +25 ms: the pose in between is interpolated
    x = frames[1].T_odom_base[0, 3]
    assert x == pytest.approx(0.1)


# --- whole-bag problems ----------------------------------------------------------------------


def _truncate(path, keep: float) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


@pytest.mark.parametrize(
    ("fmt", "storage", "hint"),
    [
        ("ros1", "{name}.bag", "rosbag reindex"),
        ("rosbag2-sqlite3", "{name}/{name}.db3", "sqlite3"),
        ("rosbag2-mcap", "{name}/{name}.mcap", "mcap recover"),
    ],
)
def test_truncated_bag_is_source_error(make_bag, tmp_path, fmt, storage, hint):
    bag = make_bag(fmt)
    name = bag.path.name.removesuffix(".bag")
    storage_file = tmp_path / storage.format(name=name)
    _truncate(storage_file, keep=0.5 if fmt != "rosbag2-mcap" else 0.0005)
    with pytest.raises(SourceError, match="truncated or corrupt") as info:
        list(_source(bag).frames())
    assert storage_file.name in str(info.value) and hint in str(info.value)


@pytest.mark.parametrize("suffix", [".bag", ".mcap", ".db3"])
def test_garbage_file_is_source_error(tmp_path, suffix):
    path = tmp_path / f"junk{suffix}"
    path.write_bytes(b"this is not a bag " * 100)
    with pytest.raises(SourceError, match=f"{path}.*truncated or corrupt"):
        list(BagSource(BagSource.Config(path=str(path))).frames())


@pytest.mark.parametrize("path", ["missing.bag", "notes.txt"])
def test_not_a_bag(tmp_path, path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(SourceError, match=r"does not exist|is not a ROS bag"):
        list(BagSource(BagSource.Config(path=str(tmp_path / path))).frames())


def test_truncated_mcap_is_read_up_to_its_last_complete_chunk(make_bag, caplog):
    bag = make_bag("mcap", n_frames=40, size=(64, 48))
    _truncate(bag.path, keep=0.7)
    with caplog.at_level(logging.WARNING):
        frames, _ = _frames(bag)
    assert 0 < len(frames) < 40
    # the last image before the cut can have odometry only before it: its pose is then the last
    # one received (held within tolerance, not interpolated), so it is not checked exactly
    _assert_matches(frames[:-1], bag, range(len(frames) - 1))
    assert frames[-1].stamp_ns == bag.stamps_ns[len(frames) - 1]
    assert "has no MCAP footer" in caplog.text


def test_preflight_checks_path_and_topics_of_every_format_without_reading_frames(
    make_bag, input_format, monkeypatch
):
    bag = make_bag(input_format)
    monkeypatch.setattr(BagSource, "_first_pass", lambda *_: pytest.fail("preflight read frames"))
    _source(bag).preflight()
    with pytest.raises(SourceError, match="has no image topic '/nope'"):
        _source(bag, image_topic="/nope").preflight()
    with pytest.raises(SourceError, match=r"does not exist; check source\.path"):
        BagSource(BagSource.Config(path=str(bag.path) + "_missing")).preflight()


def test_preflight_of_an_interrupted_mcap_checks_only_its_path(make_bag, monkeypatch):
    """Only a scan of every chunk lists its topics: frames() does that once, not preflight."""
    bag = make_bag("mcap", n_frames=10, size=(64, 48))
    _truncate(bag.path, keep=0.7)
    monkeypatch.setattr(
        "flint.io.bag_reader.SalvagedMcap.__init__", lambda *_: pytest.fail("preflight scanned")
    )
    _source(bag, image_topic="/nope").preflight()


def test_rosbag2_directory_without_metadata(make_bag):
    bag = make_bag("rosbag2-sqlite3")
    (bag.path / "metadata.yaml").unlink()
    frames, _ = _frames(bag)
    assert len(frames) == 5


def test_missing_image_topic_lists_image_topics(make_bag):
    bag = make_bag(image_topic="/front/image_color")
    with pytest.raises(SourceError) as info:
        list(_source(bag, image_topic="/camera/image_raw").frames())
    msg = str(info.value)
    assert "/front/image_color (sensor_msgs/msg/Image)" in msg
    assert "source.image_topic=" in msg


def test_compressed_topic_is_listed_with_its_type(make_bag):
    bag = make_bag(compressed="jpeg", image_topic="/cam/compressed")
    with pytest.raises(SourceError, match=r"/cam/compressed \(sensor_msgs/msg/CompressedImage\)"):
        list(_source(bag, image_topic="/cam/image").frames())


def test_no_camera_info_is_source_error(make_bag):
    with pytest.raises(SourceError, match="no CameraInfo topic '/camera/camera_info'"):
        list(_source(make_bag(camera_info=False)).frames())


def test_missing_odometry_topic_is_source_error(make_bag):
    with pytest.raises(SourceError, match=r"source\.odom_topic=''"):
        list(_source(make_bag(odom=False), odom_topic="/odom").frames())


def test_missing_camera_tf_lists_frames(make_bag):
    bag = make_bag(tf_static=False)
    with pytest.raises(SourceError) as info:
        list(_source(bag).frames())
    msg = str(info.value)
    assert "no tf path from 'base_link' to 'camera_optical'" in msg
    assert "frames: base_link, odom" in msg


def test_missing_tf_for_pose_lists_frames(make_bag):
    with pytest.raises(SourceError, match="no tf path from 'map' to 'base_link'"):
        list(_source(make_bag(), odom_topic="", odom_frame="map").frames())


# --- per-frame problems: skipped, counted, warned once ----------------------------------------


@pytest.mark.parametrize(
    ("fault", "reason", "compressed"),
    [
        ("bad_encoding", "unsupported encoding 16UC1", None),
        ("corrupt", "malformed image", None),
        ("corrupt", "undecodable compressed image", "jpeg"),
        ("nan_pose", "non-finite pose", None),
        ("no_pose", "no pose within tolerance", None),
        ("backwards", "timestamp went backwards", None),
        ("uncalibrated", "invalid camera_info", None),
    ],
)
def test_bad_frames_are_skipped_and_counted(make_bag, caplog, fault, reason, compressed):
    bag = make_bag(compressed=compressed, n_frames=6, faults={2: fault, 4: fault})
    with caplog.at_level(logging.WARNING, logger="flint.io.bag_source"):
        frames, source = _frames(bag)
    _assert_matches(frames, bag, [0, 1, 3, 5], tolerance=12 if compressed else 0)
    assert source.stats.skipped == {reason: 2}
    assert source.stats.delivered == 4
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and reason in warnings[0].getMessage()


def test_odometry_too_far_from_image_is_skipped(make_bag):
    bag = make_bag(n_frames=3)
    frames, source = _frames(bag, tolerance_s=0.01)  # odometry is 25 ms away from each image
    assert frames == [] and source.stats.skipped == {"no pose within tolerance": 3}


def _keep_one_camera_info(bag, keep: int, tmp_path):
    """A copy of ``bag`` with only its ``keep``-th camera_info, as a latched camera_info records."""
    out = tmp_path / f"latched_{bag.path.name}"
    with AnyReader([bag.path]) as reader, BagWriter(out, bag.fmt) as writer:
        infos = [c for c in reader.connections if c.topic == bag.camera_info_topic]
        kept = list(reader.messages(connections=infos))[keep][1]
        for conn, stamp, raw in reader.messages():
            if conn.topic != bag.camera_info_topic or stamp == kept:
                msg = reader.deserialize(raw, conn.msgtype)
                writer.write(conn.topic, msg, stamp, latched=conn.topic == "/tf_static")
    return dataclasses.replace(bag, path=out)


@pytest.mark.parametrize("fmt", ["ros1", "rosbag2-mcap"])
@pytest.mark.parametrize("keep", [0, 4], ids=["first", "last"])
def test_single_latched_camera_info_serves_every_image(make_bag, tmp_path, caplog, fmt, keep):
    bag = _keep_one_camera_info(make_bag(fmt), keep, tmp_path)
    with caplog.at_level(logging.INFO, logger="flint.io.bag_source"):
        frames, source = _frames(bag)
    _assert_matches(frames, bag, range(5))
    assert source.stats.delivered == 5 and not source.stats.skipped
    notes = [r for r in caplog.records if "no camera_info within" in r.getMessage()]
    assert len(notes) == 1 and notes[0].levelno == logging.INFO


def test_frames_can_be_iterated_twice(make_bag, tmp_path):
    bag = make_bag("rosbag2-mcap", n_frames=2)
    source = _source(bag)
    assert len(list(source.frames())) == len(list(source.frames())) == 2
    shutil.rmtree(bag.path)
    with pytest.raises(SourceError, match="does not exist"):
        list(source.frames())


def _nan_tf_copy(bag, tmp_path):
    """A copy of ``bag`` whose every /tf message has a NaN translation."""
    out = tmp_path / f"nan_tf_{bag.path.name}"
    with AnyReader([bag.path]) as reader, BagWriter(out, bag.fmt) as writer:
        for conn, stamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/tf":
                msg.transforms[0].transform.translation.x = float("nan")
            writer.write(conn.topic, msg, stamp, latched=conn.topic == "/tf_static")
    return dataclasses.replace(bag, path=out)


def test_non_finite_tf_is_warned_about_once_not_per_message(make_bag, tmp_path, caplog):
    bag = _nan_tf_copy(make_bag(n_frames=6), tmp_path)  # 13 /tf messages, the pose from /odom
    with caplog.at_level(logging.WARNING, logger="flint.io.bag_source"):
        frames, _ = _frames(bag)
    assert len(frames) == 6
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "ignored 13 non-finite tf edge(s)" in warnings[0], warnings


@pytest.mark.parametrize("suffix", [".mcap", ".bag", ".db3"])
def test_a_zero_byte_bag_is_one_message_saying_it_is_empty(tmp_path, suffix, caplog):
    path = tmp_path / f"empty{suffix}"
    path.write_bytes(b"")
    with caplog.at_level(logging.WARNING), pytest.raises(SourceError) as info:
        list(BagSource(BagSource.Config(path=str(path))).frames())
    assert "is empty (0 bytes)" in str(info.value) and "mcap recover" not in str(info.value)
    assert not caplog.records, "one message, not a warning before it"


@pytest.mark.parametrize("fmt", ["rosbag2-mcap", "ros1"])
def test_expected_frames_come_from_the_index_for_a_progress_total(make_bag, fmt) -> None:
    bag = make_bag(fmt, n_frames=7)
    assert BagSource(BagSource.Config(**bag.source_options())).expected_frames() == 7
    every = BagSource(BagSource.Config(**bag.source_options(every=3)))
    assert every.expected_frames() == 3
    capped = BagSource(BagSource.Config(**bag.source_options(max_frames=2)))
    assert capped.expected_frames() == 2
