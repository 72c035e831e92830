"""Fast backbone runtimes: same features as fp32 eager (cosine >= 0.99), same capabilities and
backbone id, usable as the ``backbone.runtime`` option. Real (tiny, random) DINOv3 models and
the real EfficientNet-Lite0; nothing is downloaded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from flint.core.errors import ConfigError, PluginError
from flint.core.hookspecs import Register, hookimpl
from flint.core.ipm import GridSpec
from flint.core.pipeline import Pipeline
from flint.core.registry import Registry, build_config
from flint.plugins.backbones.dinov3 import DinoV3ViTS16, dinov3_tiny_config
from flint.plugins.backbones.runtime import (
    MIN_COSINE,
    RUNTIMES,
    AcceleratedBackbone,
    accelerate,
    feature_cosine,
    get_runtime,
    synthetic_images,
)
from flint.testing import ListFrameSource, RecordingSink, check_backbone, make_frame, random_head

transformers = pytest.importorskip("transformers", reason="DINOv3 needs flint[dinov3]")

_NEEDS = {
    "onnxruntime": "onnxruntime",
    "onnxruntime_int8": "onnxruntime",
    "openvino": "openvino",
    "openvino_bf16": "openvino",
    "openvino_int8": "nncf",
}


class TinyDinoV3(DinoV3ViTS16):
    """Two 32-wide blocks with the ViT-S/16 layout, under its own id."""

    name = "dinov3_tiny_runtime_test"

    @classmethod
    def reference_config(cls):  # type: ignore[no-untyped-def]
        return dinov3_tiny_config()


@pytest.fixture(autouse=True)
def _compiled_models_in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLINT_CACHE_DIR", str(tmp_path / "compiled"))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> TinyDinoV3:
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("tiny-dinov3")
    transformers.DINOv3ViTModel(dinov3_tiny_config()).save_pretrained(path)
    config = build_config(TinyDinoV3, {"weights": str(path), "input_size": [64, 96]}, "test")
    return TinyDinoV3(config)


def _needs(runtime: str) -> None:
    if runtime in _NEEDS:
        pytest.importorskip(_NEEDS[runtime], reason=f"runtime {runtime} needs {_NEEDS[runtime]}")


FAST = ["torch_bf16", "onnxruntime", "onnxruntime_int8", "openvino", "openvino_bf16"]


@pytest.mark.parametrize("runtime", FAST)
def test_runtime_keeps_the_features_of_fp32_eager(tiny: TinyDinoV3, runtime: str) -> None:
    _needs(runtime)
    fast = accelerate(tiny, runtime)
    assert isinstance(fast, AcceleratedBackbone)
    assert (fast.name, fast.backbone_id) == (tiny.name, tiny.backbone_id)
    assert (fast.feature_dim, fast.grid_shape, fast.input_size) == (32, (4, 6), (64, 96))
    images = synthetic_images((80, 100), count=2, seed=5)  # resized by preprocess
    reference = tiny.extract(images).features
    features = fast.extract(images).features
    assert features.shape == reference.shape == (2, 32, 4, 6)
    assert feature_cosine(reference, features)["min"] >= MIN_COSINE
    check_backbone(fast)


def test_eager_is_the_backbone_itself(tiny: TinyDinoV3) -> None:
    assert accelerate(tiny, "eager") is tiny


def test_unknown_runtime_lists_the_options(tiny: TinyDinoV3) -> None:
    with pytest.raises(ConfigError, match=r"unknown backbone runtime 'tensorrt'.*openvino_bf16"):
        accelerate(tiny, "tensorrt")


def test_every_runtime_declares_a_known_precision() -> None:
    assert {r.precision for r in RUNTIMES.values()} <= {"fp32", "bf16", "int8"}
    assert get_runtime("onnxruntime_int8").calibrated and not get_runtime("openvino").calibrated


class _TinyPlugin:
    @hookimpl
    def register_backbones(self, register: Register) -> None:
        register(TinyDinoV3)


def test_runtime_is_a_backbone_option_and_heads_run_on_it(tmp_path: Path) -> None:
    """``backbone.runtime=openvino`` through the registry, then a whole pipeline pass."""
    pytest.importorskip("openvino", reason="runtime openvino needs openvino")
    torch.manual_seed(0)
    transformers.DINOv3ViTModel(dinov3_tiny_config()).save_pretrained(tmp_path)
    reg = Registry.load(extra=[("tiny", _TinyPlugin())])
    node = {"weights": str(tmp_path), "input_size": [32, 48], "runtime": "openvino"}
    backbone = reg.create("backbone", TinyDinoV3.name, node)
    assert isinstance(backbone, AcceleratedBackbone) and backbone.runtime.name == "openvino"
    sink = RecordingSink()
    heads = {"a": random_head(backbone, seed=0), "b": random_head(backbone, seed=1)}
    frames = [make_frame(i, seed=i) for i in range(2)]
    Pipeline(backbone, heads, GridSpec(x_max=4, y_min=-2, y_max=2), [sink]).run(
        ListFrameSource(frames)
    )
    assert [set(e.costmaps) for e in sink.estimates] == [{"a", "b"}] * 2


def test_a_new_batch_size_is_compiled_on_first_use(tiny: TinyDinoV3) -> None:
    pytest.importorskip("onnxruntime")
    fast = accelerate(tiny, "onnxruntime")
    assert isinstance(fast, AcceleratedBackbone)
    assert len(fast._compiled) == 1
    images = synthetic_images(tiny.input_size, count=3)
    three = fast.extract(images).features
    assert len(fast._compiled) == 2
    one = fast.extract(images[:1]).features
    assert torch.allclose(three[:1], one, atol=1e-4)


def test_a_shape_compiled_later_gets_the_threads_the_backbone_was_built_with(
    tiny: TinyDinoV3,
) -> None:
    """A pipeline caps torch at one thread beside OpenVINO; a batch size compiled after that
    must still get the pool the backbone was built for, not torch's capped count."""
    pytest.importorskip("openvino")
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        fast = accelerate(tiny, "openvino")
        assert isinstance(fast, AcceleratedBackbone) and fast.own_threads
        torch.set_num_threads(1)
        fast.extract(synthetic_images(tiny.input_size, count=2))
        assert torch.get_num_threads() == 1  # the build's count was put back
        for forward in fast._compiled.values():
            compiled = forward._request.get_compiled_model()  # type: ignore[attr-defined]
            assert int(compiled.get_property("INFERENCE_NUM_THREADS")) == 2
    finally:
        torch.set_num_threads(before)


def test_int8_calibration_batches_match_the_batch_size(tiny: TinyDinoV3) -> None:
    fast = AcceleratedBackbone(
        tiny, get_runtime("onnxruntime_int8"), synthetic_images(tiny.input_size, 2)
    )
    batches = fast._calibration_batches(torch.zeros(3, 3, 64, 96))
    assert [tuple(b.shape) for b in batches] == [(3, 3, 64, 96)]
    assert fast._calibration_batches(torch.zeros(1, 3, 64, 96))[0].shape == (1, 3, 64, 96)


def test_a_runtime_that_cannot_compile_names_itself(tiny: TinyDinoV3) -> None:
    """A runtime failing to compile (or to run) is a PluginError naming it and the way out."""

    def broken(*_: object) -> object:
        raise RuntimeError("no kernel for you")

    from dataclasses import replace

    runtime = replace(get_runtime("openvino"), name="broken", build=broken)
    with pytest.raises(PluginError, match=r"runtime 'broken' cannot run .*eager"):
        AcceleratedBackbone(tiny, runtime).extract(synthetic_images(tiny.input_size, 1))


def test_efficientnet_exports_through_onnx_with_folded_same_padding() -> None:
    """EfficientNet pads its stride-2 kernels from the input shape; the export folds that."""
    pytest.importorskip("onnxruntime")
    from flint.plugins.backbones.efficientnet import EfficientNetLite0

    backbone = EfficientNetLite0(EfficientNetLite0.Config(input_size=[64, 96]))
    fast = accelerate(backbone, "onnxruntime")
    images = synthetic_images((64, 96), count=1)
    cos = feature_cosine(backbone.extract(images).features, fast.extract(images).features)
    assert cos["min"] >= 0.999


def test_feature_cosine_is_per_patch() -> None:
    a = torch.ones(1, 2, 1, 2)
    b = a.clone()
    b[0, :, 0, 1] = torch.tensor([1.0, -1.0])
    cos = feature_cosine(a, b)
    assert cos["min"] == pytest.approx(0.0) and cos["mean"] == pytest.approx(0.5)


def test_synthetic_calibration_images_are_uint8_rgb() -> None:
    images = synthetic_images((40, 56), count=3)
    assert len(images) == 3 and all(i.shape == (40, 56, 3) and i.dtype == np.uint8 for i in images)
    assert images[0].std() > 5  # texture, not flat colour


def test_breakdown_splits_a_vit_into_matmuls_attention_and_the_rest(tiny: TinyDinoV3) -> None:
    pytest.importorskip("openvino", reason="the OpenVINO breakdown needs openvino")
    from flint.bench.measure import backbone_flops
    from flint.bench.ops import ATTENTION, FUSED, MATMUL, OTHER, breakdowns

    ops = breakdowns(tiny, ["eager", "openvino", "onnxruntime"], repeats=1)
    assert set(ops) == {"eager", "openvino"}  # onnxruntime has no per-node profile here
    eager, ov = ops["eager"], ops["openvino"]
    assert eager[MATMUL]["gflop"] > 0 and eager[ATTENTION]["gflop"] > 0
    total = sum(v["gflop"] for v in eager.values()) * 1e9
    assert total == pytest.approx(backbone_flops(tiny))
    assert ov[MATMUL]["gflop"] == eager[MATMUL]["gflop"] and ov[FUSED]["gflop"] > 0
    assert all(v["ms"] > 0 for v in (eager[MATMUL], eager[ATTENTION], ov[MATMUL]))
    assert eager[OTHER]["gflop"] == 0


def test_a_breakdown_that_fails_is_recorded_not_raised(tiny: TinyDinoV3, monkeypatch) -> None:
    from flint.bench import ops as bench_ops

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("no CPU plugin")

    monkeypatch.setattr(bench_ops, "openvino_breakdown", broken)
    failed: dict[str, str] = {}
    ops = bench_ops.breakdowns(tiny, ["eager", "openvino_bf16"], failed, repeats=1)
    assert set(ops) == {"eager"}
    assert failed == {"breakdown:openvino_bf16": "RuntimeError: no CPU plugin"}
