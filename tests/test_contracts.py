"""The contract checks of flint.testing, run on FLINT's own built-in plugins."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader

from flint.core.ipm import GridSpec
from flint.core.pipeline import Pipeline
from flint.core.types import Estimate
from flint.io.bag_source import BagSource
from flint.io.png_sink import PngSink
from flint.io.rosbag2_sink import Rosbag2Sink
from flint.plugins.backbones.efficientnet import EfficientNetLite0
from flint.testing import (
    Emitted,
    FakeBackbone,
    ListFrameSource,
    check_backbone,
    check_head,
    check_sink,
    check_source,
    make_frame,
    random_head,
)


def test_efficientnet_meets_the_backbone_contract() -> None:
    check_backbone(EfficientNetLite0(EfficientNetLite0.Config(input_size=[64, 96])))


def test_fake_backbone_and_random_head_meet_their_contracts() -> None:
    backbone = FakeBackbone()
    check_backbone(backbone)
    check_head(random_head(backbone))


def test_bag_source_meets_the_source_contract(make_bag: Callable[..., Any]) -> None:
    bag = make_bag(n_frames=3)
    frames = check_source(BagSource(BagSource.Config(**bag.source_options())), min_frames=3)
    assert [f.stamp_ns for f in frames] == bag.stamps_ns


def _estimates(heads: tuple[str, ...] = ("h",)) -> list[Estimate]:
    backbone = FakeBackbone()
    pipe = Pipeline(
        backbone,
        {h: random_head(backbone, seed=i) for i, h in enumerate(heads)},
        GridSpec(x_max=4, y_min=-2, y_max=2),
    )
    return pipe.process([make_frame(i * 10**8) for i in range(3)])


def _mcap_costmaps(path: Path, topic: str, heads: tuple[str, ...]) -> list[Emitted]:
    """The OccupancyGrids of a rosbag2 directory, decoded by mcap_ros2 (not FLINT's reader)."""
    decoder = pytest.importorskip("mcap_ros2.decoder", reason="needs mcap-ros2-support")
    head_of = {topic if i == 0 else f"{topic}/{h}": h for i, h in enumerate(heads)}
    (mcap_file,) = path.glob("*.mcap")
    out = []
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[decoder.DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            if channel.topic in head_of:
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                cells = np.asarray(msg.data, np.int8).reshape(msg.info.height, msg.info.width)
                out.append(Emitted(stamp, head_of[channel.topic], cells))
    return out


def test_mcap_sink_meets_the_sink_contract(tmp_path: Path) -> None:
    heads = ("stego", "traj")
    sink = Rosbag2Sink(Rosbag2Sink.Config(path=str(tmp_path / "out")))
    got = check_sink(
        sink, _estimates(heads), lambda: _mcap_costmaps(tmp_path / "out", "/flint/costmap", heads)
    )
    assert len(got) == 6


def test_png_sink_meets_the_sink_contract(tmp_path: Path) -> None:
    out = tmp_path / "out"

    def pictures() -> list[Emitted]:
        names = [p.stem.rsplit("_", 1) for p in sorted(out.glob("*.png"))]
        assert all(cv2.imread(str(p)) is not None for p in out.glob("*.png"))
        return [Emitted(int(stamp), head) for head, stamp in names]

    check_sink(PngSink(PngSink.Config(path=str(out), every=1)), _estimates(), pictures)


def test_the_sink_contract_catches_a_file_sink_that_drops_frames(tmp_path: Path) -> None:
    out = tmp_path / "out"
    sink = PngSink(PngSink.Config(path=str(out), every=2))  # every second frame only
    with pytest.raises(AssertionError, match="did not emit"):
        check_sink(
            sink,
            _estimates(),
            lambda: [Emitted(int(p.stem.rsplit("_", 1)[1]), "h") for p in out.glob("*.png")],
        )


def test_list_source_meets_the_source_contract() -> None:
    check_source(ListFrameSource([make_frame(i) for i in range(2)]), min_frames=2)
