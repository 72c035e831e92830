"""``flint bench`` and the pieces it measures with: its JSON and table, synthetic frames, FLOP
counting, and the pipeline's prefetch (decode overlapped with the backbone). Behaviour only:
no assertion here depends on how fast this machine is."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from flint.bench.frames import SyntheticConfig, SyntheticFrameSource, decode_jpeg, encode_jpeg
from flint.bench.harness import random_weights
from flint.bench.measure import count_flops, matmul_gflops
from flint.bench.options import BenchOptions
from flint.cli import main
from flint.core.errors import ConfigError, FrameError, SourceError
from flint.core.interfaces import FrameSource, Head
from flint.core.ipm import GridSpec
from flint.core.pipeline import Pipeline
from flint.core.types import Estimate, Frame
from flint.plugins.backbones.runtime import RUNTIMES
from flint.testing import (
    FakeBackbone,
    ListFrameSource,
    RecordingSink,
    check_source,
    make_frame,
    random_head,
)

SPEC = GridSpec(x_max=4.0, y_min=-2.0, y_max=2.0)
SMALL = [
    "repeats=2",
    "frames=2",
    "warmup=1",
    "heads=2",
    "resolution=[96]",
    "image_size=[96,128]",
    "matmul_size=64",
    "progress=false",
    "threads=2",
]
STAGES = {"source", "preprocess", "backbone", "heads", "ipm", "sink:mcap", "frame"}


@pytest.fixture(autouse=True)
def _compiled_models_in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLINT_CACHE_DIR", str(tmp_path / "compiled"))


def _bench(tmp_path: Path, *overrides: str) -> dict:
    out = tmp_path / "bench.json"
    code = main(["bench", *SMALL, f"out={out}", f"scratch={tmp_path / 'scratch'}", *overrides])
    assert code == 0
    return json.loads(out.read_text())


def test_bench_reports_every_stage_rates_and_heads(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rep = _bench(tmp_path, "runtime=eager")
    (variant,) = rep["variants"].values()
    assert set(variant["stages_ms"]) >= STAGES
    assert all(set(v) == {"min", "median"} for v in variant["stages_ms"].values())
    assert variant["fps"]["best"] >= variant["fps"]["median"] > 0
    assert variant["backbone_gflops"]["best"] > 0 and variant["fraction_of_matmul_fp32"]["best"] > 0
    assert variant["cosine_ok"] and variant["cosine_vs_fp32_eager"]["min"] == pytest.approx(1.0)
    assert rep["backbone"]["name"] == "efficientnet_lite0" and rep["backbone"]["grid"] == [6, 6]
    assert rep["backbone"]["gflop_per_frame"] > 0
    assert rep["heads"]["count"] == 2 and "RANDOM" in rep["heads"]["weights"]
    assert {"alone_ms", "fused_ms", "marginal_ms", "ipm_per_head_ms", "extra_head_ms"} <= set(
        rep["head_costs_ms"]["2"]
    )
    assert rep["matmul_fp32"]["2"]["gflops_best"] > 0
    assert set(rep["matmul_limits"]) == {"fp32", "bf16", "int8"}
    assert variant["precision"] == "fp32" and variant["fraction_of_limit"]["best"] > 0
    assert rep["paper_reference"]["ms_per_frame"] == 68.2
    text = capsys.readouterr().out
    for label in ("decode (source)", "backbone", "heads (2 fused)", "ipm (2 heads)", "sink:mcap"):
        assert label in text
    assert "RANDOM" in text and "68.2 ms/frame" in text


def test_bench_compares_variants_in_one_run(tmp_path: Path) -> None:
    rep = _bench(tmp_path, "runtime=[eager,torch_bf16]", "prefetch=[0,2]", "batch=2")
    assert list(rep["variants"]) == [
        "eager@2t",
        "eager@2t+prefetch2",
        "torch_bf16@2t",
        "torch_bf16@2t+prefetch2",
    ]
    assert rep["baseline"] == "eager@2t"
    assert rep["variants"]["eager@2t"]["speedup_vs_baseline"]["frame"] == pytest.approx(1.0)
    assert "source_wait" in rep["variants"]["eager@2t+prefetch2"]["stages_ms"]
    assert rep["variants"]["torch_bf16@2t"]["precision"] == "bf16"
    assert rep["variants"]["torch_bf16@2t"]["cosine_ok"]


def test_a_runtime_that_cannot_be_built_is_reported_not_fatal(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*_: object) -> object:
        raise RuntimeError("this CPU lacks the kernel")

    monkeypatch.setitem(RUNTIMES, "openvino", replace(RUNTIMES["openvino"], build=broken))
    rep = _bench(tmp_path, "runtime=[eager,openvino]")
    assert list(rep["variants"]) == ["eager@2t"]
    assert "lacks the kernel" in rep["failed"]["openvino@2t"]


def test_bench_times_dinov3_with_random_weights_labelled_as_such(tmp_path: Path) -> None:
    pytest.importorskip("transformers", reason="DINOv3 needs flint[dinov3]")
    rep = _bench(
        tmp_path, "backbone=dinov3_vits16", "backbone.weights=random", "frames=1", "runtime=eager"
    )
    assert "RANDOM" in rep["backbone"]["weights"]
    assert rep["backbone"]["feature_dim"] == 384
    # 36 patches + 5 prefix tokens at 96x96: 12 blocks of linear layers and attention.
    assert rep["backbone"]["gflop_per_frame"] == pytest.approx(_vits16_gflop(41), rel=0.01)


def _vits16_gflop(tokens: int, d: int = 384, mlp: int = 1536, blocks: int = 12) -> float:
    linear = 2 * tokens * (4 * d * d + 2 * d * mlp)
    attention = 2 * 2 * tokens * tokens * d
    patch_embed = 2 * (tokens - 5) * 3 * 16 * 16 * d
    return (blocks * (linear + attention) + patch_embed) / 1e9


def test_dinov3_without_weights_says_how_to_time_it(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", *SMALL, "backbone=dinov3_vits16"]) == 2
    assert "backbone.weights=random" in capsys.readouterr().err


def test_random_weights_are_only_for_dinov3(tmp_path: Path) -> None:
    from flint.plugins.backbones.efficientnet import EfficientNetLite0

    with pytest.raises(ConfigError, match="weights=random is for the DINOv3 backbones"):
        random_weights(EfficientNetLite0, tmp_path)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"runtime": "tensorrt"}, "unknown backbone runtime 'tensorrt'"),
        ({"repeats": 0}, "repeats=0"),
        ({"resolution": [1, 2, 3]}, "resolution"),
        ({"repeat": 3}, "no option 'repeat'"),
        ({"prefetch": [-1]}, r"prefetch must be 0 or more, got \[-1\]"),
        ({"matmul_size": 0}, "matmul_size must be 16 or more, got 0"),
        ({"cosine_frames": 0}, "cosine_frames must be 1 or more, got 0"),
        ({"out": "/proc/self/x/bench.json"}, "cannot write out=/proc/self/x/bench.json"),
    ],
)
def test_bad_bench_options_are_config_errors(overrides: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        BenchOptions.from_config(OmegaConf.create(overrides))


def test_single_values_are_accepted_for_lists() -> None:
    opts = BenchOptions.from_config(OmegaConf.create({"runtime": "openvino", "threads": 1}))
    assert opts.runtime == ["openvino"] and opts.threads == [1] and opts.prefetch == [0]


def test_synthetic_frames_decode_to_the_camera_size_in_time_order() -> None:
    source = SyntheticFrameSource(SyntheticConfig(image_size=[48, 64], frames=5, distinct=2))
    frames = check_source(source, min_frames=5)
    assert frames[0].image.shape == (48, 64, 3) and frames[0].T_odom_base is not None
    assert np.array_equal(frames[0].image, frames[2].image)
    assert not np.array_equal(frames[0].image, frames[1].image)
    assert frames[1].T_odom_base[0, 3] > frames[0].T_odom_base[0, 3]


def test_jpeg_round_trip_keeps_the_image() -> None:
    image = SyntheticFrameSource(SyntheticConfig(image_size=[96, 128])).images[0]
    decoded = decode_jpeg(encode_jpeg(image))
    assert decoded.shape == image.shape
    assert np.abs(decoded.astype(int) - image.astype(int)).mean() < 4


def test_flops_are_counted_for_matmuls_and_attention() -> None:
    linear = torch.nn.Linear(8, 4)
    assert count_flops(linear, torch.zeros(3, 8)) == 2 * 3 * 8 * 4
    q = torch.zeros(1, 2, 10, 4)
    sdpa = torch.nn.functional.scaled_dot_product_attention
    assert count_flops(lambda x: sdpa(x, x, x), q) == 2 * (2 * 2 * 10 * 10 * 4)


def test_matmul_rate_is_positive() -> None:
    assert matmul_gflops(64, repeats=1) > 0


def _frames(n: int) -> list[Frame]:
    return [make_frame(i, seed=i) for i in range(n)]


def test_prefetch_gives_the_same_estimates_and_times_the_wait() -> None:
    backbone = FakeBackbone()
    heads = {"h": random_head(backbone)}
    plain, ahead = RecordingSink(), RecordingSink()
    Pipeline(backbone, heads, SPEC, [plain]).run(ListFrameSource(_frames(6)))
    pipe = Pipeline(backbone, heads, SPEC, [ahead])
    summary = pipe.run(ListFrameSource(_frames(6)), prefetch=2, batch_size=4)
    assert summary.frames == 6
    for a, b in zip(plain.estimates, ahead.estimates, strict=True):
        np.testing.assert_array_equal(a.costmaps["h"].data, b.costmaps["h"].data)
    assert {"source", "source_wait"} <= set(summary.stages_ms)


class _PickyBackbone(FakeBackbone):
    """Refuses black images in its preprocess (as a wrong encoding would be refused) and
    notes the thread each preprocess ran on."""

    def __init__(self) -> None:
        super().__init__()
        self.preprocessed_on: list[str] = []

    def preprocess(self, images):  # type: ignore[no-untyped-def]
        self.preprocessed_on.append(threading.current_thread().name)
        if any(not img.any() for img in images):
            raise FrameError("this image is black")
        return super().preprocess(images)


def test_prefetch_makes_the_backbone_input_ahead_and_skips_a_frame_it_cannot_make() -> None:
    """Prefetching reads and preprocesses frames on its own thread (the backbone's thread
    only runs the backbone), gives the same estimates, and a frame whose input cannot be made
    is skipped and counted exactly as without prefetching."""
    black = np.zeros((96, 128, 3), np.uint8)
    frames = [make_frame(i, image=black if i == 2 else None, seed=i) for i in range(6)]
    results = {}
    for prefetch in (0, 2):
        backbone = _PickyBackbone()
        sink = RecordingSink()
        summary = Pipeline(backbone, {"h": random_head(backbone)}, SPEC, [sink]).run(
            ListFrameSource(list(frames)), prefetch=prefetch, overlap=bool(prefetch)
        )
        assert summary.frames == 5 and summary.skipped["FrameError"] == 1
        assert [e.frame.stamp_ns for e in sink.estimates] == [0, 1, 3, 4, 5]
        results[prefetch] = (sink.estimates, backbone.preprocessed_on)
    (plain, plain_threads), (ahead, ahead_threads) = results[0], results[2]
    for a, b in zip(plain, ahead, strict=True):
        np.testing.assert_array_equal(a.costmaps["h"].data, b.costmaps["h"].data)
    main_thread = threading.current_thread().name
    assert set(plain_threads) == {main_thread}
    # ahead: every frame on the prefetch thread; the black one once more on the main thread,
    # which raises the error the frame is skipped for
    assert ahead_threads.count("flint-prefetch") == 6 and ahead_threads.count(main_thread) == 1


class _FailingSource(FrameSource):
    name = "failing"

    def __init__(self, good: int) -> None:
        super().__init__(None)
        self.good = good
        self.closed_on: str | None = None

    def frames(self) -> Iterator[Frame]:
        yield from _frames(self.good)
        raise SourceError("the bag is truncated")

    def close(self) -> None:
        self.closed_on = threading.current_thread().name


def test_a_source_error_on_the_prefetch_thread_reaches_the_caller() -> None:
    backbone = FakeBackbone()
    sink = RecordingSink()
    source = _FailingSource(good=3)
    with pytest.raises(SourceError, match="truncated"):
        Pipeline(backbone, {"h": random_head(backbone)}, SPEC, [sink]).run(source, prefetch=1)
    assert len(sink.estimates) == 3 and sink.closed == 1
    assert source.closed_on == threading.current_thread().name
    assert not [t for t in threading.enumerate() if t.name == "flint-prefetch"]


def test_stopping_early_stops_the_prefetch_thread() -> None:
    backbone = FakeBackbone()
    source = SyntheticFrameSource(SyntheticConfig(image_size=[48, 64]))  # endless
    summary = Pipeline(backbone, {"h": random_head(backbone)}, SPEC).run(
        source, max_frames=4, prefetch=3
    )
    assert summary.frames == 4
    assert not [t for t in threading.enumerate() if t.name == "flint-prefetch"]


def test_overlap_gives_the_same_estimates_in_order() -> None:
    backbone = FakeBackbone()
    heads = {"a": random_head(backbone, seed=0), "b": random_head(backbone, seed=1)}
    plain, overlapped = RecordingSink(), RecordingSink()
    Pipeline(backbone, heads, SPEC, [plain]).run(ListFrameSource(_frames(7)), batch_size=2)
    summary = Pipeline(backbone, heads, SPEC, [overlapped]).run(
        ListFrameSource(_frames(7)), batch_size=2, overlap=True, prefetch=2
    )
    assert summary.frames == 7 and overlapped.closed == 1
    assert [e.frame.stamp_ns for e in overlapped.estimates] == list(range(7))
    for a, b in zip(plain.estimates, overlapped.estimates, strict=True):
        np.testing.assert_array_equal(a.costmaps["b"].data, b.costmaps["b"].data)
    assert not [t for t in threading.enumerate() if t.name == "flint-post"]


class _SlowSink(RecordingSink):
    """Marks while it writes, slowly (the post-backbone stage of the overlap thread)."""

    name = "slow"

    def __init__(self) -> None:
        super().__init__()
        self.busy = False

    def write(self, estimate: Estimate) -> None:
        self.busy = True
        time.sleep(0.02)
        super().write(estimate)
        self.busy = False


class _WatchingBackbone(FakeBackbone):
    """Notes, on every pass, whether the sink was writing at the same time."""

    def __init__(self, sink: _SlowSink) -> None:
        super().__init__()
        self.sink = sink
        self.beside_sink: list[bool] = []

    def forward(self, batch: torch.Tensor) -> torch.Tensor:
        time.sleep(0.01)
        self.beside_sink.append(self.sink.busy)
        return super().forward(batch)


@pytest.mark.parametrize("cores_free", [1, 2])
def test_overlap_waits_for_the_post_stage_while_no_core_is_free(cores_free: int) -> None:
    """With overlap on, the backbone runs beside the heads and sinks of the previous frame only
    while the thread governor sees a core to spare; with one, each frame runs alone."""
    sink = _SlowSink()
    backbone = _WatchingBackbone(sink)
    pipe = Pipeline(
        backbone, {"h": random_head(backbone)}, SPEC, [sink], threads=lambda: cores_free
    )
    summary = pipe.run(ListFrameSource(_frames(8)), overlap=True)
    assert summary.frames == 8 and [e.frame.stamp_ns for e in sink.estimates] == list(range(8))
    overlapped = sum(backbone.beside_sink)
    if cores_free == 1:
        assert overlapped == 0
    else:
        assert overlapped >= 3, backbone.beside_sink  # 10 ms passes beside 20 ms writes


class _BrokenSink(RecordingSink):
    name = "broken"

    def write(self, estimate: Estimate) -> None:
        if estimate.frame.stamp_ns == 2:
            raise OSError("disk full")
        super().write(estimate)


def test_a_sink_error_on_the_overlap_thread_reaches_the_caller() -> None:
    backbone = FakeBackbone()
    sink = _BrokenSink()
    with pytest.raises(OSError, match="disk full"):
        Pipeline(backbone, {"h": random_head(backbone)}, SPEC, [sink]).run(
            ListFrameSource(_frames(6)), overlap=True
        )
    assert [e.frame.stamp_ns for e in sink.estimates] == [0, 1] and sink.closed == 1
    assert not [t for t in threading.enumerate() if t.name == "flint-post"]


class _PickyHead(Head):
    """Refuses black frames (all-zero features) with a FrameError."""

    name = "picky"
    backbone_id = "fake"
    feature_dim = 8
    strategy = "test"

    def logits(self, features: torch.Tensor) -> torch.Tensor:
        if not features.any():
            raise FrameError("this frame is black")
        return features[:, 0]


def test_a_frame_error_after_the_backbone_is_skipped_and_counted_with_overlap() -> None:
    black = np.zeros((96, 128, 3), np.uint8)
    frames = [make_frame(i, image=black if i in (1, 3) else None, seed=i) for i in range(5)]
    sink = RecordingSink()
    summary = Pipeline(FakeBackbone(), {"p": _PickyHead()}, SPEC, [sink]).run(
        ListFrameSource(frames), overlap=True
    )
    assert summary.frames == 3 and summary.skipped["FrameError"] == 2
    assert [e.frame.stamp_ns for e in sink.estimates] == [0, 2, 4]


def test_live_sources_are_never_read_ahead() -> None:
    backbone = FakeBackbone()
    summary = Pipeline(backbone, {"h": random_head(backbone)}, SPEC).run(
        ListFrameSource(_frames(3), live=True), prefetch=4
    )
    assert summary.frames == 3 and "source_wait" not in summary.stages_ms


def test_synthetic_raw_frames_decode_to_the_same_images() -> None:
    def first(encoding: str) -> np.ndarray:
        source = SyntheticFrameSource(SyntheticConfig(image_size=[48, 64], encoding=encoding))
        return next(iter(source.frames())).image

    assert np.array_equal(first("bgr8"), first("rgb8"))
    assert np.abs(first("jpeg").astype(int) - first("rgb8")).mean() < 8  # lossy, but alike


def test_unknown_synthetic_encoding_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="jpeg, bgr8, rgb8"):
        SyntheticFrameSource(SyntheticConfig(encoding="png"))


def test_operator_breakdown_accounts_for_the_flops() -> None:
    from flint.bench.measure import backbone_flops
    from flint.bench.ops import KINDS, OTHER, breakdown_text, op_breakdown

    backbone = FakeBackbone()
    ops = op_breakdown(backbone, repeats=1)
    assert set(ops) <= {*KINDS, OTHER} and ops["matmul (linear)"]["gflop"] > 0
    assert sum(v["gflop"] for v in ops.values()) * 1e9 == pytest.approx(backbone_flops(backbone))
    assert all(v["ms"] >= 0 for v in ops.values())
    assert "of matmul" in breakdown_text("eager", ops, matmul_gflops=100.0)


def test_load_pairs_every_variant_with_a_competing_process(tmp_path: Path) -> None:
    rep = _bench(tmp_path, "runtime=eager", "threads=[0,1]", "load=[0,1]")
    variants = rep["variants"]
    assert list(variants) == ["eager@auto", "eager@auto+load1", "eager@1t", "eager@1t+load1"]
    assert variants["eager@auto"]["fps_vs_no_load"] is None
    assert variants["eager@1t+load1"]["fps_vs_no_load"] > 0
    assert variants["eager@auto+load1"]["load"] == 1
    assert len(variants["eager@auto"]["threads_used"]) == 2  # one per repeat
    assert set(rep["matmul_limits"]["fp32"]) == {"0", "1"}


def test_auto_threads_run_torch_on_one_thread_beside_openvino(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("openvino")
    rep = _bench(tmp_path, "runtime=[eager,openvino]", "threads=[0,2]")
    caps = {label: v["torch_threads_cap"] for label, v in rep["variants"].items()}
    assert caps == {"eager@auto": 0, "eager@2t": 0, "openvino@auto": 1, "openvino@2t": 0}
    assert "(torch 1)" in capsys.readouterr().out


def test_competitors_spin_only_when_engaged_and_end_with_the_run() -> None:
    from flint.bench.load import CompetingLoad

    with CompetingLoad(2) as load:
        procs = list(load._procs)
        with load.engaged(1):
            assert all(p.poll() is None for p in procs)
    assert all(p.poll() is not None for p in procs)


def test_real_frames_check_the_cosine_on_frames_calibration_did_not_see(tmp_path: Path) -> None:
    import cv2

    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(4):
        image = SyntheticFrameSource(SyntheticConfig(image_size=[96, 128], seed=10 + i)).images[0]
        cv2.imwrite(str(folder / f"{i}.png"), image)
    rep = _bench(tmp_path, "runtime=eager", f"real_frames=[{folder}]")
    (variant,) = rep["variants"].values()
    assert variant["cosine_real_held_out"]["min"] == pytest.approx(1.0)
    assert rep["real_frames"] == [f"{folder} (4 frames)"]


def test_a_missing_real_frame_source_is_a_config_error(tmp_path: Path) -> None:
    from flint.bench.realframes import load_real_frames

    with pytest.raises(ConfigError, match="does not exist"):
        load_real_frames([str(tmp_path / "nowhere")])


def test_the_optimum_peer_is_refused_for_a_backbone_without_transformers(tmp_path: Path) -> None:
    pytest.importorskip("openvino", reason="the optimum-style peer runs on OpenVINO")
    rep = _bench(tmp_path, "runtime=[eager,optimum_openvino]")
    assert list(rep["variants"]) == ["eager@2t"]
    assert "not a Hugging Face transformers model" in rep["failed"]["optimum_openvino@2t"]
