"""Which EfficientNet-Lite0 layers must stay fp32 for its bf16 features to pass on real frames.

    .venv/bin/python scripts/efficientnet_bf16_layers.py runs/demo/test_logs/arid_3 \
        runs/demo/logs/forest_1 skimage

Compiles the 512x512 network on OpenVINO in bf16 with each candidate set of layers kept at fp32
(:func:`flint.plugins.backbones.runtime.keep_layers_fp32`) and prints, against fp32 eager
PyTorch on the real frames given (bags, image folders or ``skimage``, 16 frames each, as
``flint bench real_frames=``): the per-patch cosine (min, mean, share of patches under 0.99)
and the backbone's time for one frame (min / median of 80: eight rounds of 10 that visit
every variant in turn). Needs a CPU with bf16 units; elsewhere OpenVINO runs every variant in
fp32. docs/speed.md, seventh pass.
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
ROUNDS = 8


def _blocks(first: int, last: int) -> list[rt.LayerSelector]:
    """Whole blocks: their convolutions, and their activations and residual adds (named
    ``net._blocks.<b>/aten::…``); without the activations the CPU plugin fails to compile."""
    blocks = range(first, last + 1)
    return [(f"net._blocks.{b}.", CONV) for b in blocks] + [
        (f"net._blocks.{b}/", ("Clamp", "Add")) for b in blocks
    ]


def _depthwise(first: int, last: int) -> list[rt.LayerSelector]:
    return [(f"net._blocks.{b}._depthwise_conv/", CONV) for b in range(first, last + 1)]


STEM: list[rt.LayerSelector] = [("net._conv_stem/", ("Convolution", "Add"))]
VARIANTS: dict[str, list[rt.LayerSelector] | None] = {
    "fp32 (OpenVINO)": None,
    "all bf16": [],
    "stem": STEM,
    "blocks 0-3": _blocks(0, 3),
    "blocks 4-10": _blocks(4, 10),
    "blocks 11-15": _blocks(11, 15),
    "every add": [("net.", ("Add",))],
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
    requests, rows = {}, {}
    for name, layers in VARIANTS.items():
        model = rt.openvino_model(module, batch[:1])
        if layers:
            model = rt.keep_layers_fp32(model, layers)
        precision = "f32" if layers is None else "bf16"
        try:
            compiled = core.compile_model(model, "CPU", rt._ov_config(precision))
        except RuntimeError as exc:  # some sets trip the CPU plugin ("object is not initialized")
            rows[name] = f"does not compile: {str(exc).strip().splitlines()[-1][:60]}"
            continue
        request = requests[name] = compiled.create_infer_request()
        out = torch.cat(
            [torch.from_numpy(request.infer({0: b[None].numpy()})[0].copy()) for b in batch]
        )
        d = reference.shape[1]
        a = reference.permute(0, 2, 3, 1).reshape(-1, d).double()
        b = out.permute(0, 2, 3, 1).reshape(-1, d).double()
        cos = torch.nn.functional.cosine_similarity(a, b, dim=1)
        share = 100 * float((cos < rt.MIN_COSINE).double().mean())
        rows[name] = f"{float(cos.min()):8.5f} {float(cos.mean()):8.5f} {share:6.2f}%"
    # timed in rounds that visit every variant in turn, so a slow stretch of a shared machine
    # falls on all of them
    one = batch[:1].numpy()
    times: dict[str, list[float]] = {name: [] for name in requests}
    for _ in range(ROUNDS):
        for name, request in requests.items():
            for _ in range(3):
                request.infer({0: one})
            for _ in range(10):
                t0 = time.perf_counter()
                request.infer({0: one})
                times[name].append(1e3 * (time.perf_counter() - t0))
    print(f"{'fp32 layers':34} {'cos min':>8} {'mean':>8} {'< 0.99':>7}  backbone ms min / median")
    for name, row in rows.items():
        t = times.get(name)
        timing = f"  {min(t):6.2f} / {float(np.median(t)):6.2f}" if t else ""
        print(f"{name:34} {row}{timing}")


if __name__ == "__main__":
    main()
