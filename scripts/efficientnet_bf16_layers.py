"""Which EfficientNet-Lite0 layers must stay fp32 for its bf16 features to pass on real frames.

    .venv/bin/python scripts/efficientnet_bf16_layers.py runs/demo/test_logs/arid_3 \
        runs/demo/logs/forest_1 skimage

Compiles the 512x512 network on OpenVINO in bf16 with each candidate set of layers kept at fp32
(:func:`flint.plugins.backbones.runtime.keep_layers_fp32`) and prints, against fp32 eager
PyTorch on the real frames given (bags, image folders or ``skimage``, 16 frames each, as
``flint bench real_frames=``): the per-patch cosine (min, mean, share of patches under 0.99)
and the backbone's time for one frame (min / median of 30, after 5). Needs a CPU with bf16
units; elsewhere OpenVINO runs every variant in fp32. docs/speed.md, seventh pass.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from flint.bench.realframes import load_real_frames
from flint.plugins.backbones import runtime as rt
from flint.plugins.backbones.efficientnet import EfficientNetLite0

CONV = ("Convolution", "GroupConvolution", "Add")


def _blocks(first: int, last: int, kinds: tuple[str, ...] = CONV) -> list[rt.LayerSelector]:
    return [(f"net._blocks.{b}.", kinds) for b in range(first, last + 1)]


def _depthwise(first: int, last: int) -> list[rt.LayerSelector]:
    return [(f"net._blocks.{b}._depthwise_conv/", CONV) for b in range(first, last + 1)]


STEM: list[rt.LayerSelector] = [("net._conv_stem/", ("Convolution", "Add"))]
VARIANTS: dict[str, list[rt.LayerSelector] | None] = {
    "fp32 (OpenVINO)": None,
    "all bf16": [],
    "stem": STEM,
    "blocks 0-3": _blocks(0, 3),
    "every depthwise": _depthwise(0, 15),
    "depthwise 0-3": _depthwise(0, 3),
    "stem + depthwise 0 (the default)": list(EfficientNetLite0.bf16_fp32_layers),
    "stem + depthwise 0-1": STEM + _depthwise(0, 1),
    "stem + depthwise 0-3": STEM + _depthwise(0, 3),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("frames", nargs="+", help="bags, image folders or skimage")
    args = parser.parse_args()
    ov = rt._require("openvino", "openvino")
    torch.set_num_threads(2)
    backbone = EfficientNetLite0(EfficientNetLite0.Config(runtime="eager"))
    real = load_real_frames(args.frames)
    frames = real.calibration + real.held_out
    batch = backbone.preprocess(frames)
    with torch.no_grad():
        reference = torch.cat([backbone.forward(b[None]) for b in batch])
    module = rt.BackboneModule(backbone)
    core = ov.Core()
    print(f"{len(frames)} frames: {', '.join(real.sources)}")
    print(f"{'fp32 layers':34} {'cos min':>8} {'mean':>8} {'< 0.99':>7}  backbone ms min / median")
    for name, layers in VARIANTS.items():
        model = rt.openvino_model(module, batch[:1])
        if layers:
            model = rt.keep_layers_fp32(model, layers)
        precision = "f32" if layers is None else "bf16"
        try:
            compiled = core.compile_model(model, "CPU", rt._ov_config(precision))
        except RuntimeError as exc:  # some sets trip the CPU plugin ("object is not initialized")
            print(f"{name:34} does not compile: {str(exc).strip().splitlines()[-1][:80]}")
            continue
        request = compiled.create_infer_request()
        out = torch.cat(
            [torch.from_numpy(request.infer({0: b[None].numpy()})[0].copy()) for b in batch]
        )
        d = reference.shape[1]
        a = reference.permute(0, 2, 3, 1).reshape(-1, d).double()
        b = out.permute(0, 2, 3, 1).reshape(-1, d).double()
        cos = torch.nn.functional.cosine_similarity(a, b, dim=1)
        one = batch[:1].numpy()
        for _ in range(5):
            request.infer({0: one})
        times = []
        for _ in range(30):
            t0 = time.perf_counter()
            request.infer({0: one})
            times.append(1e3 * (time.perf_counter() - t0))
        print(
            f"{name:34} {float(cos.min()):8.5f} {float(cos.mean()):8.5f} "
            f"{100 * float((cos < rt.MIN_COSINE).double().mean()):6.2f}%  "
            f"{min(times):6.2f} / {float(np.median(times)):6.2f}"
        )


if __name__ == "__main__":
    main()
