"""Would OpenVINO's throughput mode (two streams of one thread, two frames in flight) beat the
latency mode FLINT compiles (one request on every thread) on a 2-core machine?

    .venv/bin/python scripts/ov_streams.py [--rounds 3] [--frames 120]

Builds EfficientNet-Lite0 as ``runtime=openvino_bf16`` does (bf16, its first layers kept at
fp32) and, per round, times: one request at two threads and at one thread (a frame's latency,
min / median of 60), then ``NUM_STREAMS=2`` with one thread each through an ``AsyncInferQueue``
of two requests, and one stream of two threads the same way (ms per frame of throughput over
``--frames`` frames). Rounds interleave the modes, so a change in the host's speed shows.
docs/speed.md, ninth pass.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
import torch

from flint.plugins.backbones.efficientnet import EfficientNetLite0
from flint.plugins.backbones.runtime import (
    BackboneModule,
    fp32_layers_of,
    keep_layers_fp32,
    openvino_model,
)


def _config(threads: int, streams: int = 0) -> dict[str, Any]:
    config: dict[str, Any] = {
        "INFERENCE_PRECISION_HINT": "bf16",
        "INFERENCE_NUM_THREADS": threads,
        "ENABLE_CPU_PINNING": False,
    }
    if streams:
        config |= {"PERFORMANCE_HINT": "THROUGHPUT", "NUM_STREAMS": streams}
    else:
        config["PERFORMANCE_HINT"] = "LATENCY"
    return config


def latency_ms(core: Any, model: Any, batch: np.ndarray, threads: int) -> tuple[float, float]:
    request = core.compile_model(model, "CPU", _config(threads)).create_infer_request()
    for _ in range(10):
        request.infer({0: batch})
    times = []
    for _ in range(60):
        t0 = time.perf_counter()
        request.infer({0: batch})
        times.append(time.perf_counter() - t0)
    return float(np.min(times)) * 1e3, float(np.median(times)) * 1e3


def throughput_ms(
    ov: Any, core: Any, model: Any, batch: np.ndarray, streams: int, frames: int
) -> float:
    compiled = core.compile_model(model, "CPU", _config(2, streams))
    queue = ov.AsyncInferQueue(compiled, streams)
    for _ in range(10):
        queue.start_async({0: batch})
    queue.wait_all()
    t0 = time.perf_counter()
    for _ in range(frames):
        queue.start_async({0: batch})
    queue.wait_all()
    return (time.perf_counter() - t0) / frames * 1e3


def main() -> None:
    import openvino as ov

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--frames", type=int, default=120)
    args = parser.parse_args()
    module = BackboneModule(EfficientNetLite0())
    example = torch.randn(1, 3, 512, 512, generator=torch.Generator().manual_seed(0))
    model = keep_layers_fp32(openvino_model(module, example), fp32_layers_of(module, "bf16"))
    core, batch = ov.Core(), example.numpy()
    for r in range(args.rounds):
        two, one = latency_ms(core, model, batch, 2), latency_ms(core, model, batch, 1)
        streams = throughput_ms(ov, core, model, batch, 2, args.frames)
        single = throughput_ms(ov, core, model, batch, 1, args.frames)
        print(
            f"round {r + 1}: latency (min / median) 2 threads {two[0]:.1f} / {two[1]:.1f} ms, "
            f"1 thread {one[0]:.1f} / {one[1]:.1f} ms; throughput 2 streams x 1 thread "
            f"{streams:.1f} ms/frame, 1 stream x 2 threads {single:.1f} ms/frame"
        )


if __name__ == "__main__":
    main()
