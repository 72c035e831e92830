"""The contract checks of flint.testing, run on FLINT's own built-in plugins."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from flint.core.ipm import GridSpec
from flint.core.pipeline import Pipeline
from flint.io.bag_source import BagSource
from flint.io.png_sink import PngSink
from flint.io.rosbag2_sink import Rosbag2Sink
from flint.plugins.backbones.efficientnet import EfficientNetLite0
from flint.testing import (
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


@pytest.mark.parametrize("sink_cls", [Rosbag2Sink, PngSink])
def test_file_sinks_meet_the_sink_contract(tmp_path: Path, sink_cls: type) -> None:
    backbone = FakeBackbone()
    pipe = Pipeline(backbone, {"h": random_head(backbone)}, GridSpec(x_max=4, y_min=-2, y_max=2))
    estimates = pipe.process([make_frame(i) for i in range(2)])
    check_sink(sink_cls(sink_cls.Config(path=str(tmp_path / "out"))), estimates)
    assert (tmp_path / "out").exists()


def test_list_source_meets_the_source_contract() -> None:
    check_source(ListFrameSource([make_frame(i) for i in range(2)]), min_frames=2)
