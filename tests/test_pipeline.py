"""The pipeline: one backbone pass per frame for all heads, IPM, sinks, timing, bad frames."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch

from flint.core.errors import CheckpointError, ConfigError, FrameError
from flint.core.heads import MLPHead, TraversabilityMLP
from flint.core.interfaces import LabelSample, LabelStrategy
from flint.core.ipm import GridSpec, GroundProjector
from flint.core.pipeline import Pipeline
from flint.core.types import Estimate, PatchLabels
from flint.testing import (
    Emitted,
    FakeBackbone,
    ListFrameSource,
    RecordingSink,
    check_sink,
    make_frame,
    random_head,
    recorded,
)

SPEC = GridSpec(x_max=6.0, y_min=-3.0, y_max=3.0)


def _heads(backbone: FakeBackbone, n: int) -> dict[str, MLPHead]:
    return {f"h{i}": random_head(backbone, seed=i) for i in range(n)}


def test_backbone_runs_once_per_frame_for_four_heads() -> None:
    backbone = FakeBackbone()
    sink = RecordingSink()
    frames = [make_frame(i, seed=i) for i in range(3)]
    summary = Pipeline(backbone, _heads(backbone, 4), SPEC, [sink]).run(ListFrameSource(frames))
    assert backbone.calls == 3
    assert summary.frames == 3 and len(sink.estimates) == 3
    assert 0 < summary.frames_s <= summary.wall_s
    assert summary.head_precision == "fp32" and "heads at fp32" in summary.table()
    est = sink.estimates[0]
    assert set(est.probabilities) == set(est.costmaps) == {"h0", "h1", "h2", "h3"}
    assert {"source", "preprocess", "backbone", "heads", "ipm", "sink:recording"} <= set(
        summary.stages_ms
    )
    assert sink.opened == 1 and sink.closed == 1


def test_costmap_is_the_heads_probability_through_the_ipm() -> None:
    backbone = FakeBackbone()
    head = random_head(backbone)
    frame = make_frame(7)
    sink = RecordingSink()
    Pipeline(backbone, {"h": head}, SPEC, [sink]).run(ListFrameSource([frame]))
    with torch.no_grad():
        p = torch.sigmoid(head.logits(backbone.extract([frame.image]).features))[0].numpy()
    expected = GroundProjector(
        SPEC, frame.camera, frame.T_base_camera, backbone.grid_shape
    ).project(p, 7)
    np.testing.assert_array_equal(sink.estimates[0].costmaps["h"].data, expected.data)
    assert np.allclose(sink.estimates[0].probabilities["h"], p, atol=1e-6)


def test_batched_replay_matches_frame_by_frame() -> None:
    backbone = FakeBackbone()
    heads = _heads(backbone, 2)
    frames = [make_frame(i, seed=i) for i in range(5)]
    one, many = RecordingSink(), RecordingSink()
    Pipeline(backbone, heads, SPEC, [one]).run(ListFrameSource(frames))
    Pipeline(backbone, heads, SPEC, [many]).run(ListFrameSource(frames), batch_size=4)
    for a, b in zip(one.estimates, many.estimates, strict=True):
        np.testing.assert_array_equal(a.costmaps["h1"].data, b.costmaps["h1"].data)


def test_head_from_another_backbone_is_refused() -> None:
    backbone = FakeBackbone()
    other = MLPHead(
        TraversabilityMLP(8), backbone_id="dinov3_vits16", strategy="stego", metadata={}
    )
    with pytest.raises(
        CheckpointError, match=r"trained on backbone dinov3_vits16.*pass backbone=dinov3_vits16"
    ):
        Pipeline(backbone, {"stego": other}, SPEC)


def test_a_bad_frame_is_skipped_and_the_run_goes_on() -> None:
    backbone = FakeBackbone()
    pipe = Pipeline(backbone, _heads(backbone, 1), SPEC, [RecordingSink()])
    original = pipe.process

    def flaky(frames, *rest):  # type: ignore[no-untyped-def]
        if frames[0].stamp_ns == 1:
            raise FrameError("corrupt frame")
        return original(frames, *rest)

    pipe.process = flaky  # type: ignore[method-assign]
    summary = pipe.run(ListFrameSource([make_frame(i) for i in range(3)]))
    assert summary.frames == 2 and summary.skipped["FrameError"] == 1


def test_max_frames_and_summary_table() -> None:
    backbone = FakeBackbone()
    src = ListFrameSource([make_frame(i) for i in range(5)])
    summary = Pipeline(backbone, _heads(backbone, 1), SPEC, [RecordingSink()]).run(
        src, max_frames=2
    )
    assert summary.frames == 2 and src.closed
    assert "2 frames" in summary.table() and "backbone" in summary.table()
    assert summary.as_dict()["stages_ms"]["backbone"]["count"] == 2


class HalfStrategy(LabelStrategy):
    name = "half"

    def label(self, sample: LabelSample) -> PatchLabels:
        lab = np.full(sample.grid_shape, -1, dtype=np.int8)
        lab[sample.grid_shape[0] // 2 :] = 1
        return PatchLabels(lab, self.name)


def test_label_strategies_run_on_the_stream() -> None:
    backbone = FakeBackbone()
    sink = RecordingSink()
    Pipeline(backbone, {}, SPEC, [sink], {"half": HalfStrategy()}).run(
        ListFrameSource([make_frame()])
    )
    assert sink.estimates[0].labels["half"].positive_fraction == 0.5


def test_trajectory_strategies_are_refused_in_a_stream() -> None:
    @dataclass
    class Horizon:
        horizon_s: float = 2.0

    class NeedsPath(HalfStrategy):
        Config = Horizon

    assert NeedsPath().needs_trajectory and not HalfStrategy().needs_trajectory
    with pytest.raises(ConfigError, match=r"'p' needs the future.*flint label strategy=p"):
        Pipeline(FakeBackbone(), {}, SPEC, [], {"p": NeedsPath()})


def test_no_heads_is_an_error() -> None:
    with pytest.raises(ConfigError, match=r"\+head=<name>"):
        Pipeline(FakeBackbone(), {}, SPEC)


def test_recording_sink_passes_the_sink_contract() -> None:
    backbone = FakeBackbone()
    sink = RecordingSink()
    est = Pipeline(backbone, _heads(backbone, 1), SPEC).process([make_frame()])
    check_sink(sink, est, lambda: recorded(sink))
    assert len(sink.estimates) == 1


def test_the_sink_contract_fails_a_sink_that_emits_nothing() -> None:
    class Silent(RecordingSink):
        def write(self, estimate: Estimate) -> None:
            pass

    backbone = FakeBackbone()
    sink = Silent()
    est = Pipeline(backbone, _heads(backbone, 1), SPEC).process([make_frame()])
    with pytest.raises(AssertionError, match="did not emit"):
        check_sink(sink, est, lambda: recorded(sink))


def test_the_sink_contract_fails_a_sink_that_changes_cells() -> None:
    backbone = FakeBackbone()
    sink = RecordingSink()
    est = Pipeline(backbone, _heads(backbone, 1), SPEC).process([make_frame()])

    def tampered() -> list[Emitted]:
        return [Emitted(e.stamp_ns, e.head, np.zeros_like(e.data)) for e in recorded(sink)]

    with pytest.raises(AssertionError, match="differ"):
        check_sink(sink, est, tampered)


def test_ctrl_c_ends_the_run_but_keeps_the_summary_and_closes_sinks() -> None:
    backbone = FakeBackbone()
    sink = RecordingSink()
    pipe = Pipeline(backbone, _heads(backbone, 1), SPEC, [sink])
    original = pipe.process

    def interrupted(frames, *rest):  # type: ignore[no-untyped-def]
        if frames[0].stamp_ns == 2:
            raise KeyboardInterrupt
        return original(frames, *rest)

    pipe.process = interrupted  # type: ignore[method-assign]
    summary = pipe.run(ListFrameSource([make_frame(i) for i in range(5)]))
    assert summary.interrupted and summary.frames == 2 and sink.closed == 1
    assert summary.as_dict()["interrupted"] is True


def test_sinks_close_in_the_reverse_order_of_opening() -> None:
    events: list[str] = []

    class Logged(RecordingSink):
        def __init__(self, tag: str) -> None:
            super().__init__()
            self.tag = tag

        def open(self) -> None:
            events.append(f"open {self.tag}")

        def close(self) -> None:
            events.append(f"close {self.tag}")

    backbone = FakeBackbone()
    pipe = Pipeline(backbone, {"h": random_head(backbone)}, SPEC, [Logged("a"), Logged("b")])
    pipe.run(ListFrameSource([make_frame(1)]))
    assert events == ["open a", "open b", "close b", "close a"]


_SIGNAL_MID_WRITE = """
import json, os, signal, sys
from flint.core.interrupts import signals_interrupt
from flint.core.ipm import GridSpec
from flint.core.pipeline import Pipeline
from flint.testing import FakeBackbone, ListFrameSource, RecordingSink, make_frame, random_head

sig = sys.argv[1]


class SignalsMidWrite(RecordingSink):
    def write(self, estimate):
        if len(self.estimates) == 1:  # half-way through writing the second frame
            os.kill(os.getpid(), getattr(signal, sig))
        super().write(estimate)


backbone = FakeBackbone()
first, second = SignalsMidWrite(), RecordingSink()
heads = {"h0": random_head(backbone)}
pipe = Pipeline(backbone, heads, GridSpec(x_max=6.0, y_min=-3.0, y_max=3.0), [first, second])
with signals_interrupt():
    summary = pipe.run(ListFrameSource([make_frame(i) for i in range(5)]))
print(json.dumps({
    "interrupted": summary.interrupted, "signal": summary.signal, "frames": summary.frames,
    "first": len(first.estimates), "second": len(second.estimates),
    "closed": [first.closed, second.closed],
}))
"""


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_while_a_frame_is_written_waits_for_the_frame_and_counts_it(sig: str) -> None:
    # In its own process: the signal goes to the whole process, and native libraries other
    # tests loaded into pytest's (DDS, OpenVINO) must not be the ones to receive it.
    import json
    import subprocess
    import sys

    res = subprocess.run(
        [sys.executable, "-c", _SIGNAL_MID_WRITE, sig], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stderr
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert got["interrupted"] and got["signal"] == sig
    assert got["frames"] == got["first"] == got["second"] == 2, (
        "the frame being written reaches every sink and is counted"
    )
    assert got["closed"] == [1, 1]
