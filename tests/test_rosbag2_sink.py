"""Rosbag2Sink output read back by independent readers, and the traversability overlay."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from flint.core.errors import ConfigError, FrameError
from flint.core.overlay import traversability_overlay
from flint.core.types import CameraModel, Costmap, Estimate, Frame
from flint.io.rosbag2_sink import Rosbag2Sink
from flint.io.rosbag2_writer import BagWriterError

STAMP = 1_700_000_000 * 10**9
T_BASE_CAMERA = np.array([[0, 0, 1, 0.3], [-1, 0, 0, 0], [0, -1, 0, 0.8], [0, 0, 0, 1]], float)


def _estimate(i: int, heads=("stego", "traj"), pose: bool = True) -> Estimate:
    rng = np.random.default_rng(i)
    stamp = STAMP + i * 10**8
    image = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    T_odom_base = np.eye(4)
    T_odom_base[0, 3] = 0.5 * i
    frame = Frame(
        stamp,
        image,
        CameraModel.from_fov(64, 48, 90),
        T_BASE_CAMERA,
        T_odom_base if pose else None,
        "camera_optical",
        i,
    )
    probs = {h: rng.random((3, 4)) for h in heads}
    costmaps = {
        h: Costmap(
            rng.integers(-1, 101, (7, 5)).astype(np.int8),
            0.25,
            (1.0, -0.5, 0.0),
            0.1 * k,
            "odom",
            stamp,
        )
        for k, h in enumerate(heads)
    }
    return Estimate(frame, probs, costmaps)


def _record(path: Path, estimates: list[Estimate], **options) -> None:
    with Rosbag2Sink(Rosbag2Sink.Config(path=str(path), **options)) as sink:
        for est in estimates:
            sink.write(est)


def _decoded(path: Path) -> list[tuple[str, int, object]]:
    """(topic, log time, message) of every message, via the mcap package and mcap_ros2."""
    decoder = pytest.importorskip(
        "mcap_ros2.decoder", reason="reading sink output independently needs mcap-ros2-support"
    )
    (mcap_file,) = path.glob("*.mcap")
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[decoder.DecoderFactory()])
        return [
            (channel.topic, message.log_time, decoded)
            for _, channel, message, decoded in reader.iter_decoded_messages()
        ]


def _by_topic(messages, topic):
    return [m for t, _, m in messages if t == topic]


def test_costmaps_read_back_cell_for_cell(tmp_path):
    estimates = [_estimate(i) for i in range(3)]
    _record(tmp_path / "out", estimates)
    messages = _decoded(tmp_path / "out")
    for topic, head in [("/flint/costmap", "stego"), ("/flint/costmap/traj", "traj")]:
        grids = _by_topic(messages, topic)
        assert len(grids) == 3
        for grid, est in zip(grids, estimates, strict=True):
            costmap = est.costmaps[head]
            info = grid.info
            assert (info.width, info.height, info.resolution) == (5, 7, 0.25)
            cells = np.asarray(grid.data, dtype=np.int8).reshape(info.height, info.width)
            np.testing.assert_array_equal(cells, costmap.data)
            assert grid.header.frame_id == "odom"
            assert grid.header.stamp.sec * 10**9 + grid.header.stamp.nanosec == costmap.stamp_ns
            o = info.origin
            assert (o.position.x, o.position.y, o.orientation.z, o.orientation.w) == pytest.approx(
                (1.0, -0.5, *costmap.origin_quaternion[2:])
            )


def test_overlay_image_and_tf(tmp_path):
    estimates = [_estimate(i) for i in range(3)]
    _record(tmp_path / "out", estimates)
    messages = _decoded(tmp_path / "out")
    images = _by_topic(messages, "/flint/traversability")
    assert len(images) == 3
    for img, est in zip(images, estimates, strict=True):
        assert (img.encoding, img.width, img.height, img.header.frame_id) == (
            "rgb8",
            64,
            48,
            "camera_optical",
        )
        pixels = np.frombuffer(bytes(img.data), np.uint8).reshape(48, 64, 3)
        expected = traversability_overlay(est.frame.image, est.probabilities["stego"])
        np.testing.assert_array_equal(pixels, expected)
    (static,) = _by_topic(messages, "/tf_static")
    mount = static.transforms[0]
    assert (mount.header.frame_id, mount.child_frame_id) == ("base_link", "camera_optical")
    assert mount.transform.translation.z == pytest.approx(0.8)
    poses = _by_topic(messages, "/tf")
    assert [p.transforms[0].transform.translation.x for p in poses] == pytest.approx([0, 0.5, 1.0])
    assert {(p.transforms[0].header.frame_id, p.transforms[0].child_frame_id) for p in poses} == {
        ("odom", "base_link")
    }


def test_output_is_a_rosbag2_directory(tmp_path):
    _record(tmp_path / "out", [_estimate(0, heads=("only",), pose=False)])
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["metadata.yaml", "out.mcap"]
    with AnyReader([tmp_path / "out"]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts == {"/tf_static": 1, "/flint/costmap": 1, "/flint/traversability": 1}


def test_custom_topics_and_overwrite(tmp_path):
    out = tmp_path / "out"
    _record(out, [_estimate(0)])
    with pytest.raises(ConfigError, match="already exists"):
        _record(out, [_estimate(0)])
    _record(out, [_estimate(1)], overwrite=True, costmap_topic="/cm", overlay_topic="/ov")
    topics = {t for t, _, _ in _decoded(out)}
    assert topics == {"/cm", "/cm/traj", "/ov", "/tf", "/tf_static"}


def test_write_before_open(tmp_path):
    sink = Rosbag2Sink(Rosbag2Sink.Config(path=str(tmp_path / "out")))
    with pytest.raises(BagWriterError, match="before open"):
        sink.write(_estimate(0))


# --- overlay --------------------------------------------------------------------------------


def test_overlay_shape_and_colours():
    image = np.full((40, 60, 3), 128, np.uint8)
    probs = np.array([[0.0, 1.0], [np.nan, 0.5]])
    out = traversability_overlay(image, probs)
    assert out.shape == image.shape and out.dtype == np.uint8
    low, high = out[5, 5].astype(int), out[5, 55].astype(int)
    assert low[0] > low[2] and high[2] > high[0]  # orange = low, blue = high
    np.testing.assert_array_equal(out[35, 5], image[35, 5])  # NaN: untouched
    assert not np.array_equal(out[35, 55], image[35, 55])


def test_overlay_colours_are_the_scale_interpolated_per_quantised_probability():
    from flint.core.overlay import colour_of

    probs = np.linspace(0.0, 1.0, 101, dtype=np.float32)[None]  # (1, 101)
    level = np.rint(probs[0] * 255.0) / 255.0  # what the uint8 index keeps of each
    stops = np.array([[245, 120, 20], [240, 240, 240], [30, 100, 230]], float)
    expected = np.stack([np.interp(level, [0.0, 0.5, 1.0], stops[:, c]) for c in range(3)], 1)
    got = colour_of(probs)[0].astype(float)
    assert colour_of(probs).shape == (1, 101, 3)
    assert np.abs(got - expected).max() <= 0.5 + 1e-9  # the table rounds to whole levels


def test_overlay_all_nan_returns_the_image():
    image = np.random.default_rng(0).integers(0, 256, (16, 16, 3), dtype=np.uint8)
    out = traversability_overlay(image, np.full((2, 2), np.nan))
    np.testing.assert_array_equal(out, image)
    assert out is not image


@pytest.mark.parametrize(
    ("image", "probs"),
    [(np.zeros((4, 4), np.uint8), np.zeros((2, 2))), (np.zeros((4, 4, 3), np.uint8), np.zeros(4))],
)
def test_overlay_rejects_bad_shapes(image, probs):
    with pytest.raises(FrameError):
        traversability_overlay(image, probs)


def test_overlay_every_thins_the_overlay_images(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    from flint.core.ipm import GridSpec
    from flint.core.pipeline import Pipeline
    from flint.testing import FakeBackbone, make_frame, random_head

    backbone = FakeBackbone()
    estimates = Pipeline(
        backbone, {"h": random_head(backbone)}, GridSpec(x_max=4, y_min=-2, y_max=2)
    ).process([make_frame(i * 10**8) for i in range(5)])
    sink = Rosbag2Sink(Rosbag2Sink.Config(path=str(tmp_path / "bag"), overlay_every=2))
    with sink:
        for est in estimates:
            sink.write(est)
    with AnyReader([tmp_path / "bag"]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/flint/costmap"] == 5 and counts["/flint/traversability"] == 3


def test_overlay_width_scales_the_image_down_never_up(tmp_path: Path) -> None:
    from flint.core.overlay import head_overlay

    estimates = [_estimate(i) for i in range(2)]
    _record(tmp_path / "small", estimates, overlay_width=32)
    _record(tmp_path / "full", estimates, overlay_width=1000)
    small = _by_topic(_decoded(tmp_path / "small"), "/flint/traversability")
    full = _by_topic(_decoded(tmp_path / "full"), "/flint/traversability")
    assert [(m.width, m.height, m.step) for m in small] == [(32, 24, 96)] * 2
    assert [(m.width, m.height) for m in full] == [(64, 48)] * 2
    est = estimates[0]
    assert head_overlay(est, width=32) is head_overlay(est, width=32)  # painted once
    assert list(est.scaled_images) == [32]  # the camera image scaled once for that width
    assert head_overlay(est).shape == (48, 64, 3)


def test_overlay_of_finite_probabilities_matches_upsampling_the_probabilities():
    import cv2

    from flint.core.overlay import _colour

    image = np.random.default_rng(1).integers(0, 256, (40, 60, 3), dtype=np.uint8)
    # Patches from 0 to 1 side by side: between them the colour must pass through the scale's
    # near-white midpoint, as colouring the upsampled probabilities does.
    probs = np.array([[0.0, 1.0, 0.1], [0.5, 0.9, 0.0]], np.float32)
    dense = cv2.resize(probs, (60, 40), interpolation=cv2.INTER_LINEAR)
    expected = cv2.addWeighted(image, 0.5, _colour(dense), 0.5, 0.0).astype(int)
    out = traversability_overlay(image, probs).astype(int)
    assert np.abs(out - expected).max() <= 3


def test_costmap_topics_record_the_live_sinks_latched_qos(tmp_path: Path) -> None:
    _record(tmp_path / "out", [_estimate(0)])
    (mcap_file,) = (tmp_path / "out").glob("*.mcap")
    with mcap_file.open("rb") as f:
        channels = {c.topic: c for c in make_reader(f).get_summary().channels.values()}
    latched = {"reliability": "reliable", "durability": "transient_local", "depth": 1}
    for topic in ("/flint/costmap", "/flint/costmap/traj"):
        (profile,) = yaml.safe_load(channels[topic].metadata["offered_qos_profiles"])
        assert {k: profile[k] for k in latched} == latched, topic


def test_a_sink_that_never_wrote_leaves_nothing(tmp_path: Path) -> None:
    with Rosbag2Sink(Rosbag2Sink.Config(path=str(tmp_path / "a" / "bag"))):
        pass
    assert not (tmp_path / "a").exists(), "the bag is created at the first message"


def test_record_live_sinks_records_their_unknown_grids_and_closes_bags_last(
    tmp_path: Path,
) -> None:
    from flint.io.live_sink import LiveCostmapSink
    from flint.io.rosbag2_sink import record_live_sinks

    class Wire(LiveCostmapSink):
        name = "wire"

        def _connect(self) -> None: ...
        def _endpoint(self, topic: str, msgtype: str, spec: object) -> str:
            return topic

        def _send(self, endpoint: object, msgtype: str, msg: object) -> None: ...
        def _disconnect(self) -> None: ...

    bag = Rosbag2Sink(Rosbag2Sink.Config(path=str(tmp_path / "out")))
    live = Wire(Wire.Config(max_age_s=0.0))
    sinks = record_live_sinks([live, bag])
    assert sinks == [bag, live], "the bag opens first and closes last, after the live sink"
    est = _estimate(0, heads=("stego",))
    for sink in sinks:
        sink.open()
    for sink in sinks:
        sink.write(est)
    for sink in reversed(sinks):  # as the pipeline closes them
        sink.close()
    grids = _by_topic(_decoded(tmp_path / "out"), "/flint/costmap")
    assert len(grids) == 2 and set(grids[1].data) == {-1}
    assert grids[1].header.stamp.nanosec == grids[0].header.stamp.nanosec + 1
