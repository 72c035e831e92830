"""How much torch's idle OpenMP threads slow an OpenVINO backbone inside a frame.

    .venv/bin/python scripts/thread_interference.py                 # torch at its default count
    .venv/bin/python scripts/thread_interference.py --torch-threads 1
    OMP_WAIT_POLICY=PASSIVE .venv/bin/python scripts/thread_interference.py
    .venv/bin/python scripts/thread_interference.py --eager         # the eager backbone alone

Times EfficientNet-Lite0 on ``openvino_bf16`` alone, then inside a loop of what a frame does
around it on this thread (decode a 1280x720 JPEG, preprocess, backbone, one bf16 head, the
overlay's resize), medians of 40 frames, twice. Run the variants one after the other and compare
each process's "in a frame" with its own "alone". docs/speed.md, eighth pass.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable

import cv2
import numpy as np
import torch

from flint.core.heads import HeadBank, random_mlp_head
from flint.plugins.backbones.efficientnet import EfficientNetLite0
from flint.plugins.backbones.runtime import accelerate


def _median_ms(fn: Callable[[], object], n: int = 40) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return sorted(times)[n // 2] * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--torch-threads", type=int, default=0, help="0: torch's default")
    parser.add_argument("--eager", action="store_true", help="time the eager backbone alone")
    args = parser.parse_args()
    backbone = EfficientNetLite0()
    if not args.eager:
        backbone = accelerate(backbone, "openvino_bf16")
    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)
    image = np.random.default_rng(0).integers(0, 256, (720, 1280, 3), dtype=np.uint8)
    jpeg = cv2.imencode(".jpg", image)[1]
    batch = backbone.preprocess([image])
    bank = HeadBank({"h": random_mlp_head(backbone)}, precision="bf16")
    policy = os.environ.get("OMP_WAIT_POLICY", "default")
    label = f"torch threads {torch.get_num_threads()}, OMP_WAIT_POLICY {policy}"
    for _ in range(5):
        backbone.encode(batch)
    if args.eager:
        for _ in range(2):
            print(
                f"{label}: eager backbone alone {_median_ms(lambda: backbone.encode(batch)):.2f} ms"
            )
        return
    inside: list[float] = []

    def frame() -> None:
        rgb = cv2.imdecode(jpeg, cv2.IMREAD_COLOR_RGB)
        x = backbone.preprocess([rgb])
        t0 = time.perf_counter()
        grid = backbone.encode(x)
        inside.append(time.perf_counter() - t0)
        bank.probabilities(grid.features)
        cv2.resize(rgb, (640, 360), interpolation=cv2.INTER_AREA)

    for _ in range(2):
        alone = _median_ms(lambda: backbone.encode(batch))
        inside.clear()
        whole = _median_ms(frame)
        in_frame = sorted(inside)[len(inside) // 2] * 1e3
        print(
            f"{label}: backbone alone {alone:.2f} ms, in a frame {in_frame:.2f} ms, "
            f"frame {whole:.2f} ms"
        )


if __name__ == "__main__":
    main()
