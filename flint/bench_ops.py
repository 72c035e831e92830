"""Where an eager backbone's time goes: ms and GFLOP/s per kind of operator.

``flint bench breakdown=true`` profiles the fp32 eager forward (``torch.profiler``, self time
per ATen operator) and counts its FLOPs per operator (``torch.utils.flop_counter``), then groups
both into matrix multiplies (linear layers), attention, convolutions and everything else
(normalisation, activations, copies: no FLOPs counted). It tells which part of the network keeps
the backbone from the machine's matmul rate.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import torch

from flint.bench_measure import flop_counter
from flint.core.interfaces import Backbone

#: ATen operators (profiler names and FLOP-counter packet names) of each kind.
KINDS: dict[str, tuple[str, ...]] = {
    "matmul (linear)": ("addmm", "mm", "bmm", "baddbmm"),
    "attention": ("_scaled_dot_product_flash_attention_for_cpu",),
    "convolution": ("convolution", "mkldnn_convolution", "_convolution"),
}
OTHER = "other (norms, activations, copies)"


def _kind(op: str) -> str:
    name = op.removeprefix("aten::").removeprefix("aten.").split(".")[0]
    for kind, names in KINDS.items():
        if name in names:
            return kind
    return OTHER


def op_breakdown(backbone: Backbone, repeats: int = 3) -> dict[str, dict[str, float]]:
    """Per kind: ``ms`` per frame (profiler self time), ``gflop`` per frame and ``gflops``."""
    from torch.profiler import ProfilerActivity, profile

    h, w = backbone.input_size
    batch = torch.zeros(1, 3, h, w)
    counter = flop_counter()
    with torch.inference_mode():
        backbone.forward(batch)  # warm-up
        with counter:
            backbone.forward(batch)
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            for _ in range(repeats):
                backbone.forward(batch)
    flops: Counter[str] = Counter()
    for op, count in counter.get_flop_counts().get("Global", {}).items():
        flops[_kind(str(op))] += int(count)
    ms: Counter[str] = Counter()
    for event in prof.key_averages():
        ms[_kind(event.key)] += event.self_cpu_time_total / 1e3 / repeats
    out: dict[str, dict[str, float]] = {}
    for kind in (*KINDS, OTHER):
        if ms[kind] <= 0 and flops[kind] == 0:
            continue
        gflop = flops[kind] / 1e9
        out[kind] = {
            "ms": ms[kind],
            "gflop": gflop,
            "gflops": gflop / (ms[kind] / 1e3) if ms[kind] > 0 else 0.0,
        }
    return out


def breakdown_text(ops: dict[str, dict[str, float]], matmul_gflops: float) -> str:
    """The breakdown as a table, each kind's rate against the fp32 matmul rate."""
    total = sum(v["ms"] for v in ops.values()) or 1.0
    rows = [
        "eager fp32 backbone by operator kind (torch.profiler self time, one frame):",
        f"{'kind':<36} {'ms':>8} {'share':>6} {'GFLOP':>6} {'GFLOP/s':>8} {'of matmul':>9}",
    ]
    for kind, v in ops.items():
        rate = f"{v['gflops']:8.0f} {v['gflops'] / matmul_gflops:9.0%}" if v["gflop"] else ""
        rows.append(
            f"{kind:<36} {v['ms']:8.1f} {v['ms'] / total:6.0%} {v['gflop']:6.1f} {rate}".rstrip()
        )
    return "\n".join(rows)


def as_report(ops: dict[str, dict[str, float]], matmul_gflops: float) -> dict[str, Any]:
    return {"matmul_gflops": matmul_gflops, "kinds": ops}
