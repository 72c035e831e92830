"""The ``flint bench`` report: per-stage min/median per variant, derived rates, table and JSON.

Every figure is over repeats: a repeat's value is its per-frame mean. Rates use the min time
for ``best`` and the median time for ``median``; speed-ups are medians of per-repeat ratios
(baseline and candidate timed in the same round), which a busy machine disturbs least.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import Any

from flint import __version__
from flint.bench.harness import Measurements, Variant
from flint.bench.ops import as_report, breakdown_text
from flint.core.timing import format_table
from flint.plugins.backbones.runtime import MIN_COSINE

PAPER_REFERENCE = {
    "ms_per_frame": 68.2,
    "fps": 14.7,
    "where": "FLINT paper: DINOv3 ViT-S/16 + one head, CPU only, 16-thread desktop CPU",
}

_STAGE_NAMES = {
    "source": "decode (source)",
    "source_wait": "decode wait (prefetch)",
    "preprocess": "preprocess",
    "backbone": "backbone",
}


def _min_median(values: Sequence[float]) -> dict[str, float]:
    return {"min": min(values), "median": statistics.median(values)}


def report(m: Measurements) -> dict[str, Any]:
    """The JSON-ready report of one bench run."""
    flops = m.backbone["gflop_per_frame"] * 1e9
    first = m.variants[0].label
    variants = {v.label: _variant(v, m, m.rounds[first], flops) for v in m.variants}
    return {
        "flint_version": __version__,
        "machine": m.machine,
        "options": vars(m.options),
        "frames": f"synthetic {m.options.frame_encoding} frames, decoded every frame",
        "backbone": m.backbone,
        "heads": m.heads,
        "matmul_fp32": {
            str(t): {"n": m.options.matmul_size} | _rate(v) for t, v in m.matmul.items()
        },
        "matmul_limits": {
            p: {str(t): _rate(v) for t, v in by_threads.items()}
            for p, by_threads in m.limits.items()
        },
        "real_frames": m.real_frames,
        "baseline": first,
        "variants": variants,
        "failed": m.failed,
        "head_costs_ms": {str(t): c for t, c in m.head_costs.items()},
        "backbone_ops": _ops(m),
        "paper_reference": PAPER_REFERENCE,
    }


def _ops(m: Measurements) -> dict[str, Any]:
    if not m.backbone_ops:
        return {}
    return as_report(m.backbone_ops, max(m.matmul[m.options.threads[0]]))


def _rate(gflops: Sequence[float]) -> dict[str, float]:
    return {"gflops_best": max(gflops), "gflops_median": statistics.median(gflops)}


def _variant(
    v: Variant, m: Measurements, baseline: list[dict[str, float]], flops: float
) -> dict[str, Any]:
    rounds, matmul = m.rounds[v.label], m.matmul[v.threads]
    stages = sorted({s for r in rounds for s in r}, key=_stage_order)
    per_stage = {s: _min_median([r.get(s, 0.0) for r in rounds]) for s in stages}
    backbone = per_stage["backbone"]
    frame = per_stage["frame"]
    achieved = {"best": flops / backbone["min"] / 1e6, "median": flops / backbone["median"] / 1e6}
    peak = _rate(matmul)
    limit = _rate(m.limits.get(v.precision, m.limits["fp32"])[v.threads])
    cosines = [v.cosine["min"]] + ([v.cosine_real["min"]] if v.cosine_real else [])
    return {
        "runtime": v.runtime,
        "auto": v.auto,
        "threads": v.threads,
        "threads_used": v.threads_used,
        "torch_threads_cap": v.governor.torch_cap if v.governor is not None else 0,
        "prefetch": v.prefetch,
        "overlap": v.overlap,
        "load": v.load,
        "precision": v.precision,
        "build_s": v.build_s,
        "origin": v.origin,
        "cosine_vs_fp32_eager": v.cosine,
        "cosine_real_held_out": v.cosine_real,
        "cosine_ok": min(cosines) >= MIN_COSINE,
        "stages_ms": per_stage,
        "fps": {"best": 1e3 / frame["min"], "median": 1e3 / frame["median"]},
        "backbone_gflops": achieved,
        "fraction_of_matmul_fp32": {
            "best": achieved["best"] / peak["gflops_best"],
            "median": achieved["median"] / peak["gflops_median"],
        },
        "fraction_of_limit": {
            "best": achieved["best"] / max(limit["gflops_best"], 1e-9),
            "median": achieved["median"] / max(limit["gflops_median"], 1e-9),
        },
        "fps_vs_no_load": _vs_no_load(v, m),
        "non_backbone_share": {k: (frame[k] - backbone[k]) / frame[k] for k in ("min", "median")},
        "rounds_ms": rounds,
        "speedup_vs_baseline": {
            k: statistics.median(b[k] / r[k] for b, r in zip(baseline, rounds, strict=True))
            for k in ("backbone", "frame")
        },
    }


def _vs_no_load(v: Variant, m: Measurements) -> float | None:
    """A loaded variant's frames/s over its unloaded twin's, median of per-round ratios."""
    if not v.load:
        return None
    twin = next((u for u in m.variants if u.base_label == v.base_label and not u.load), None)
    if twin is None:
        return None
    pairs = zip(m.rounds[twin.label], m.rounds[v.label], strict=True)
    return statistics.median(t["frame"] / r["frame"] for t, r in pairs)


def _stage_order(stage: str) -> tuple[int, str]:
    order = ["source", "source_wait", "preprocess", "backbone", "heads", "ipm", "labels"]
    if stage in order:
        return order.index(stage), stage
    return (len(order) + (stage == "frame"), stage)


def format_report(rep: dict[str, Any]) -> str:
    """The human-readable report: header, stage table, rates, heads."""
    failed = [f"not timed: {k}: {why}" for k, why in rep["failed"].items()]
    parts = [_header(rep), "", _table(rep), *failed, "", _heads_text(rep)]
    if rep.get("backbone_ops"):
        ops = rep["backbone_ops"]
        for name, kinds in ops["runtimes"].items():
            title = "eager fp32 backbone" if name == "eager" else f"{name} backbone"
            parts += ["", breakdown_text(title, kinds, ops["matmul_gflops"])]
        parts.append("")
    parts.append(_footer(rep))
    return "\n".join(parts)


def _header(rep: dict[str, Any]) -> str:
    b, h, o, mach = rep["backbone"], rep["heads"], rep["options"], rep["machine"]
    size = "x".join(map(str, b["input_size"]))
    rates = "; ".join(
        f"{'auto' if t == '0' else t} threads: "
        + ", ".join(
            f"{p} {by[t]['gflops_best']:.0f} / {by[t]['gflops_median']:.0f}"
            for p, by in rep["matmul_limits"].items()
        )
        for t in rep["matmul_fp32"]
    )
    return "\n".join(
        [
            f"flint bench: {b['name']} (weights: {b['weights']}) at {size}, "
            f"{b['gflop_per_frame']:.1f} GFLOP/frame; batch {o['batch']}",
            f"{h['count']} heads {h['layers']}, weights {h['weights']}, "
            f"{h['gflop_per_head']:.2f} GFLOP each, {h['precision']}",
            f"{o['frames']} synthetic {o['image_size'][1]}x{o['image_size'][0]} "
            f"{o['frame_encoding']} frames x "
            f"{o['repeats']} repeats (after {o['warmup']} warm-up batches); ms per frame, "
            "min / median over repeats",
            f"machine: {mach['cpu']}, {mach['cores']} cores ({', '.join(mach['features'])}), "
            f"load {mach['load_average_1min']:.1f}" + _isa_limits(mach.get("isa_limits", {})),
            f"matmul {o['matmul_size']}^3, best / median GFLOP/s (int8: GOP/s): {rates}",
            *_runtimes_note(rep),
        ]
    )


def _runtimes_note(rep: dict[str, Any]) -> list[str]:
    notes = []
    if rep["backbone"]["name"].startswith("dinov3"):
        notes.append("eager = the plain Hugging Face transformers forward (DINOv3ViTModel, fp32)")
    notes += sorted(
        {f"{k}: {v['origin']}" for k, v in rep["variants"].items() if "(" in v["origin"]}
    )
    if rep["real_frames"]:
        notes.append(f"real frames (int8 calibration / held-out cosine): {rep['real_frames']}")
    return notes


def _table(rep: dict[str, Any]) -> str:
    variants = rep["variants"]
    stages = list(dict.fromkeys(s for v in variants.values() for s in v["stages_ms"]))
    rows = [
        [_stage_label(s, rep)] + [_pair(v["stages_ms"].get(s)) for v in variants.values()]
        for s in stages
    ]
    rows += [[name] + [fn(v) for v in variants.values()] for name, fn in _DERIVED]
    return format_table(rows, ["ms/frame (min / median)", *variants])


def _stage_label(stage: str, rep: dict[str, Any]) -> str:
    n = rep["heads"]["count"]
    if stage == "heads":
        return f"heads ({n} fused)"
    if stage == "ipm":
        return f"ipm ({n} heads)"
    if stage == "frame":
        return "frame (wall)"
    return _STAGE_NAMES.get(stage, stage)


def _pair(v: dict[str, float] | None, fmt: str = "{:.2f}") -> str:
    if v is None:
        return "-"
    return f"{fmt.format(v['min'])} / {fmt.format(v['median'])}"


_DERIVED = [
    ("frames/s (best / median)", lambda v: f"{v['fps']['best']:.1f} / {v['fps']['median']:.1f}"),
    (
        "backbone GFLOP/s",
        lambda v: f"{v['backbone_gflops']['best']:.0f} / {v['backbone_gflops']['median']:.0f}",
    ),
    (
        "  of fp32 matmul",
        lambda v: "{:.0%} / {:.0%}".format(*v["fraction_of_matmul_fp32"].values()),
    ),
    (
        "  of its precision's matmul",
        lambda v: f"{v['precision']} " + "{:.0%} / {:.0%}".format(*v["fraction_of_limit"].values()),
    ),
    ("non-backbone share", lambda v: "{:.1%} / {:.1%}".format(*v["non_backbone_share"].values())),
    (
        "speed-up backbone / frame",
        lambda v: "{:.2f}x / {:.2f}x".format(*v["speedup_vs_baseline"].values()),
    ),
    (
        "feature cosine min",
        lambda v: f"{v['cosine_vs_fp32_eager']['min']:.5f}" + ("" if v["cosine_ok"] else " FAIL"),
    ),
    (
        "  on real held-out frames",
        lambda v: f"{v['cosine_real_held_out']['min']:.5f}" if v["cosine_real_held_out"] else "-",
    ),
    (
        "frames/s vs no load",
        lambda v: "-" if v["fps_vs_no_load"] is None else f"{v['fps_vs_no_load']:.0%}",
    ),
    ("threads (auto: per repeat)", lambda v: _threads_text(v)),
    ("build s", lambda v: f"{v['build_s']:.1f}"),
]


def _threads_text(v: dict[str, Any]) -> str:
    if v["threads"]:
        return str(v["threads"])
    cap = v.get("torch_threads_cap", 0)
    torch = f" (torch {cap})" if cap else ""  # beside a backbone with its own thread pool
    return "auto " + ",".join(map(str, v["threads_used"])) + torch


def _isa_limits(limits: dict[str, str]) -> str:
    if not limits:
        return ""
    capped = ", ".join(f"{k}={v}" for k, v in limits.items())
    return (
        f"\ninstruction sets CAPPED by {capped}: torch's figures are for such a CPU, not this "
        "one; OpenVINO's MLAS matrix multiplies ignore the caps, so its figures are not"
    )


def _heads_text(rep: dict[str, Any]) -> str:
    lines = []
    for t, c in rep["head_costs_ms"].items():
        target = " (target <= 1 ms)" if len(c["alone_ms"]) > 1 else ""
        threads = "auto" if t == "0" else t
        lines.append(f"heads at {threads} threads, one frame, {_head_costs_text(c)}{target}")
        if "fp32" in c:
            lines.append(
                f"  the same at fp32: {_head_costs_text(c['fp32'])}; largest probability "
                f"difference {c['precision']} vs fp32 {c['max_probability_error_vs_fp32']:.4f}"
            )
    return "\n".join(lines)


def _head_costs_text(c: dict[str, Any]) -> str:
    alone = next(iter(c["alone_ms"].values()))
    precision = f"head_precision={c['precision']}: " if "precision" in c else ""
    if len(c["alone_ms"]) < 2:
        return f"{precision}one head {_pair(alone)} ms (extra-head cost: time heads=2 or more)"
    return (
        f"{precision}one head alone {_pair(alone)} ms, {len(c['alone_ms'])} fused "
        f"{_pair(c['fused_ms'])} ms; each extra head {_pair(c['marginal_ms'], '{:.3f}')} ms + its "
        f"IPM {_pair(c['ipm_per_head_ms'], '{:.3f}')} ms = {_pair(c['extra_head_ms'], '{:.3f}')} ms"
    )


def _footer(rep: dict[str, Any]) -> str:
    p = rep["paper_reference"]
    return (
        f"paper reference: {p['ms_per_frame']} ms/frame ({p['fps']} frames/s), {p['where']}; "
        f"cosine must stay >= {MIN_COSINE} for a runtime to count"
    )
