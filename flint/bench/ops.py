"""Where a backbone's time goes: ms and GFLOP/s per kind of operator.

``flint bench breakdown=true`` profiles the fp32 eager forward (``torch.profiler``, self time
per ATen operator) and counts its FLOPs per operator (``torch.utils.flop_counter``), then groups
both into matrix multiplies (linear layers), attention, convolutions and everything else
(normalisation, activations, copies: no FLOPs counted). For the OpenVINO runtimes being compared
it does the same with OpenVINO's per-node counters (``PERF_COUNT``) on the same model; there,
attention and the elementwise operators around it run fused in "Subgraph" nodes, so that kind
gets the attention FLOPs and its rate is a lower bound for the attention itself. It tells which
part of the network keeps the backbone from the machine's matmul rate.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from typing import Any

import torch

from flint.bench.measure import flop_counter
from flint.core.interfaces import Backbone

MATMUL, ATTENTION, CONVOLUTION = "matmul (linear)", "attention", "convolution"
OTHER = "other (norms, activations, copies)"
FUSED = "attention + fused elementwise"

#: ATen operators (profiler names and FLOP-counter packet names) of each kind.
KINDS: dict[str, tuple[str, ...]] = {
    MATMUL: ("addmm", "mm", "bmm", "baddbmm"),
    ATTENTION: ("_scaled_dot_product_flash_attention_for_cpu",),
    CONVOLUTION: ("convolution", "mkldnn_convolution", "_convolution"),
}

#: OpenVINO CPU node types of each kind (executed-graph names).
OPENVINO_KINDS: dict[str, tuple[str, ...]] = {
    MATMUL: ("FullyConnected", "MatMul"),
    FUSED: ("Subgraph", "ScaledDotProductAttention", "MHA", "Softmax"),
    CONVOLUTION: ("Convolution", "GroupConvolution"),
}

#: FLOPs of which eager kind each OpenVINO kind is credited with.
_OPENVINO_FLOPS = {MATMUL: MATMUL, FUSED: ATTENTION, CONVOLUTION: CONVOLUTION}


def _kind(op: str) -> str:
    name = op.removeprefix("aten::").removeprefix("aten.").split(".")[0]
    for kind, names in KINDS.items():
        if name in names:
            return kind
    return OTHER


def _openvino_kind(node_type: str) -> str:
    for kind, names in OPENVINO_KINDS.items():
        if node_type in names:
            return kind
    return OTHER


def flops_by_kind(backbone: Backbone) -> Counter[str]:
    """FLOPs of one eager forward of one frame, by operator kind."""
    h, w = backbone.input_size
    counter = flop_counter()
    with torch.inference_mode(), counter:
        backbone.forward(torch.zeros(1, 3, h, w))
    flops: Counter[str] = Counter()
    for op, count in counter.get_flop_counts().get("Global", {}).items():
        flops[_kind(str(op))] += int(count)
    return flops


def op_breakdown(backbone: Backbone, repeats: int = 3) -> dict[str, dict[str, float]]:
    """Per kind: ``ms`` per frame (profiler self time), ``gflop`` per frame and ``gflops``."""
    from torch.profiler import ProfilerActivity, profile

    h, w = backbone.input_size
    batch = torch.zeros(1, 3, h, w)
    with torch.inference_mode():
        backbone.forward(batch)  # warm-up
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            for _ in range(repeats):
                backbone.forward(batch)
    ms: Counter[str] = Counter()
    for event in prof.key_averages():
        ms[_kind(event.key)] += event.self_cpu_time_total / 1e3 / repeats
    return _table(ms, flops_by_kind(backbone), (*KINDS, OTHER))


def openvino_breakdown(
    backbone: Backbone, precision: str, repeats: int = 3, flops: Counter[str] | None = None
) -> dict[str, dict[str, float]]:
    """The same per OpenVINO node kind, for the model compiled at ``precision`` (f32, bf16)."""
    import openvino as ov

    from flint.plugins.backbones.runtime import BackboneModule, openvino_model

    h, w = backbone.input_size
    example = torch.zeros(1, 3, h, w)
    config = {
        "INFERENCE_PRECISION_HINT": precision,
        "INFERENCE_NUM_THREADS": torch.get_num_threads(),
        "PERFORMANCE_HINT": "LATENCY",
        "PERF_COUNT": True,
    }
    model = openvino_model(BackboneModule(backbone), example)
    request = ov.Core().compile_model(model, "CPU", config).create_infer_request()
    data = example.numpy()
    request.infer({0: data})  # warm-up
    ms: Counter[str] = Counter()
    for _ in range(repeats):
        request.infer({0: data})
        for node in request.profiling_info:
            ms[_openvino_kind(node.node_type)] += node.real_time.total_seconds() * 1e3 / repeats
    eager = flops if flops is not None else flops_by_kind(backbone)
    credited: Counter[str] = Counter({k: eager[e] for k, e in _OPENVINO_FLOPS.items()})
    return _table(ms, credited, (*OPENVINO_KINDS, OTHER))


def _table(
    ms: Counter[str], flops: Counter[str], kinds: Iterable[str]
) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for kind in kinds:
        if ms[kind] <= 0 and flops[kind] == 0:
            continue
        gflop = flops[kind] / 1e9
        out[kind] = {
            "ms": ms[kind],
            "gflop": gflop,
            "gflops": gflop / (ms[kind] / 1e3) if ms[kind] > 0 else 0.0,
        }
    return out


def breakdown_text(name: str, ops: dict[str, dict[str, float]], matmul_gflops: float) -> str:
    """One breakdown as a table, each kind's rate against the fp32 matmul rate."""
    total = sum(v["ms"] for v in ops.values()) or 1.0
    rows = [
        f"{name} by operator kind (profiled, one frame; the sum can differ from the stage time):",
        f"{'kind':<36} {'ms':>8} {'share':>6} {'GFLOP':>6} {'GFLOP/s':>8} {'of matmul':>9}",
    ]
    for kind, v in ops.items():
        rate = f"{v['gflops']:8.0f} {v['gflops'] / matmul_gflops:9.0%}" if v["gflop"] else ""
        rows.append(
            f"{kind:<36} {v['ms']:8.1f} {v['ms'] / total:6.0%} {v['gflop']:6.1f} {rate}".rstrip()
        )
    return "\n".join(rows)


def breakdowns(
    backbone: Backbone,
    runtimes: Iterable[str],
    failed: dict[str, str] | None = None,
    repeats: int = 3,
) -> dict[str, dict[str, dict[str, float]]]:
    """Eager, and every OpenVINO fp32 / bf16 runtime among ``runtimes``, by operator kind.

    A runtime that cannot be profiled is left out, its reason recorded in ``failed`` under
    ``breakdown:<runtime>``; the other breakdowns (and the caller's timings) are kept.
    """
    out = {"eager": op_breakdown(backbone, repeats)}
    flops = flops_by_kind(backbone)
    precisions = {"openvino": "f32", "openvino_bf16": "bf16"}
    for runtime in dict.fromkeys(runtimes):
        if runtime not in precisions:
            continue
        try:
            out[runtime] = openvino_breakdown(backbone, precisions[runtime], repeats, flops)
        except Exception as exc:
            if failed is not None:
                failed[f"breakdown:{runtime}"] = f"{type(exc).__name__}: {str(exc)[:200]}"
    return out


def as_report(ops: dict[str, dict[str, dict[str, float]]], matmul_gflops: float) -> dict[str, Any]:
    return {"matmul_gflops": matmul_gflops, "runtimes": ops}
