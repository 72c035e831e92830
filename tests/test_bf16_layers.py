"""EfficientNet-Lite0 in bf16 with its first layers kept at fp32 (``bf16_fp32_layers``): the
ops are marked, OpenVINO runs them in fp32 and the rest in bf16, and the features of real
photos keep the cosine check that all-bf16 fails (docs/speed.md, seventh pass)."""

from __future__ import annotations

import pytest
import torch

from flint.core.errors import PluginError
from flint.plugins.backbones import runtime as rt
from flint.plugins.backbones.efficientnet import EfficientNetLite0

ov = pytest.importorskip("openvino", reason="the fp32 layers are kept by OpenVINO")


@pytest.fixture(autouse=True)
def _compiled_models_in_tmp(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv("FLINT_CACHE_DIR", str(tmp_path / "compiled"))


def _efficientnet(size: int) -> EfficientNetLite0:
    return EfficientNetLite0(EfficientNetLite0.Config(input_size=[size, size], runtime="eager"))


def _model(backbone: EfficientNetLite0):  # type: ignore[no-untyped-def]
    size = backbone.input_size
    return rt.openvino_model(rt.BackboneModule(backbone), torch.zeros(1, 3, *size))


def test_the_selected_ops_and_only_they_are_marked() -> None:
    backbone = _efficientnet(64)
    kept = rt.keep_layers_fp32(_model(backbone), EfficientNetLite0.bf16_fp32_layers)
    marked = sorted(
        (op.get_type_name(), op.get_friendly_name().split("/")[0])
        for op in kept.get_ordered_ops()
        if "DisablePrecisionConversion_0" in op.get_rt_info()
    )
    assert marked == [
        ("Add", "__module.net._blocks.0._depthwise_conv"),
        ("Add", "__module.net._conv_stem"),
        ("Convolution", "__module.net._conv_stem"),
        ("GroupConvolution", "__module.net._blocks.0._depthwise_conv"),
    ]
    with pytest.raises(PluginError, match="no OpenVINO op matches"):
        rt.keep_layers_fp32(_model(backbone), [("net._no_such_layer/", ("Convolution",))])


def test_the_fp32_layers_change_the_cache_key_only_under_bf16() -> None:
    module = rt.BackboneModule(_efficientnet(32))
    example = torch.zeros(1, 3, 32, 32)
    assert rt.fp32_layers_of(module, "f32") == ()
    layers = rt.fp32_layers_of(module, "bf16")
    assert layers == EfficientNetLite0.bf16_fp32_layers
    plain = rt._ov_key(module, example, [], "openvino_bf16")
    kept = rt._ov_key(module, example, [], "openvino_bf16", layers)
    assert plain.digest != kept.digest


def _bf16_cpu() -> bool:
    return rt.bf16_is_fast() and "BF16" in rt._openvino_capabilities()


@pytest.mark.skipif(not _bf16_cpu(), reason="needs a CPU with bf16 units (AMX or AVX512-BF16)")
def test_photos_keep_the_cosine_check_with_the_first_layers_at_fp32() -> None:
    from tests.test_efficientnet import skimage_image

    backbone = _efficientnet(512)
    photos = [skimage_image(n) for n in ("chelsea", "coffee", "astronaut", "rocket")]
    reference = backbone.extract(photos).features
    fast = rt.accelerate(backbone, "openvino_bf16")
    assert rt.runtime_of(fast).startswith("openvino_bf16")
    cosine = rt.feature_cosine(reference, fast.extract(photos).features)
    assert cosine["min"] >= rt.MIN_COSINE, cosine
    # what OpenVINO chose: the kept convolutions in fp32, the next one in bf16
    forward = list(fast._compiled.values())[-1]  # type: ignore[attr-defined]
    ops = forward._request.get_compiled_model().get_runtime_model().get_ordered_ops()
    chosen = {
        op.get_friendly_name(): op.get_rt_info()["runtimePrecision"].astype(str)
        for op in ops
        if op.get_rt_info()["layerType"].astype(str) == "Convolution"
    }
    conv = "aten::_convolution/"
    assert chosen[f"__module.net._conv_stem/{conv}Convolution"] == "f32"
    assert chosen[f"__module.net._blocks.0._depthwise_conv/{conv}GroupConvolution"] == "f32"
    assert chosen[f"__module.net._blocks.1._expand_conv/{conv}Convolution"] == "bf16"


def test_all_bf16_fails_the_cosine_check_on_photos_where_it_runs() -> None:
    """Why the layers are kept: the same photos through the whole network in bf16."""
    if not _bf16_cpu():
        pytest.skip("needs a CPU with bf16 units (AMX or AVX512-BF16)")
    from tests.test_efficientnet import skimage_image

    backbone = _efficientnet(512)
    photos = [skimage_image(n) for n in ("chelsea", "coffee", "astronaut", "rocket")]
    reference = backbone.extract(photos).features
    compiled = ov.Core().compile_model(_model(backbone), "CPU", rt._ov_config("bf16"))
    request = compiled.create_infer_request()
    batch = backbone.preprocess(photos)
    outs = [torch.from_numpy(request.infer({0: b[None].numpy()})[0].copy()) for b in batch]
    assert rt.feature_cosine(reference, torch.cat(outs))["min"] < rt.MIN_COSINE
