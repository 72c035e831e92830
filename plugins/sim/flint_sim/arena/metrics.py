"""The arena's metrics (the paper's Table III) from the runs of each head.

Per run and per head: ``distance_m`` (driven in all, by the robot and by the operator),
``autonomy_pct`` (autonomous time over all time, the operator's included), ``longest_stretch_m``
and ``longest_stretch_s`` (the longest drive without an intervention), ``interventions``,
``major``, ``minor`` and ``driven_cost_percentile`` (paper eq. 1 on the head's own costmaps
along the path it drove). Several seeds of one head add up; the longest stretch is the longest
of any run; the percentile is the mean over every scored frame of every run.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from flint.core.driven_cost import summarise
from flint_sim.arena.episode import EpisodeResult
from flint_sim.arena.interventions import KINDS

KEYS = (
    "distance_m",
    "autonomy_pct",
    "longest_stretch_m",
    "longest_stretch_s",
    "interventions",
    "major",
    "minor",
    "driven_cost_percentile",
)
"""The keys of every head's entry in arena.json (results are compared across versions by them)."""


def stretches(track: np.ndarray, auto_s: float) -> list[tuple[float, float]]:
    """(metres, seconds) of each autonomous stretch of a run's ``(K, 4)`` track."""
    out = []
    for k in np.unique(track[:, 3]) if len(track) else []:
        seg = track[track[:, 3] == k]
        metres = float(np.hypot(*np.diff(seg[:, 1:3], axis=0).T).sum()) if len(seg) > 1 else 0.0
        out.append((metres, float(seg[-1, 0] - seg[0, 0])))
    return out


def run_metrics(result: EpisodeResult) -> dict[str, Any]:
    """One run's metrics (plus what it was: head, seed, completion, timings)."""
    parts = stretches(result.track, result.auto_s)
    auto_m = sum(m for m, _ in parts)
    kinds = Counter(i.kind for i in result.interventions)
    major = sum(i.major for i in result.interventions)
    total_s = result.auto_s + result.manual_s
    pct = summarise(result.percentiles)
    return {
        "head": result.head,
        "role": result.role,
        "seed": result.seed,
        "distance_m": round(auto_m + result.manual_m, 3),
        "autonomy_pct": round(100.0 * result.auto_s / total_s, 3) if total_s > 0 else 0.0,
        "longest_stretch_m": round(max((m for m, _ in parts), default=0.0), 3),
        "longest_stretch_s": round(max((s for _, s in parts), default=0.0), 3),
        "interventions": len(result.interventions),
        "major": int(major),
        "minor": len(result.interventions) - int(major),
        "driven_cost_percentile": None if np.isnan(pct.mean) else round(pct.mean, 3),
        "by_kind": {k: kinds.get(k, 0) for k in KINDS},
        "completed": result.completed,
        "route_m": round(result.route.length, 3),
        "progress_m": round(result.progress_m, 3),
        "autonomous_m": round(auto_m, 3),
        "autonomous_s": round(result.auto_s, 3),
        "manual_s": round(result.manual_s, 3),
        "frames": result.frames,
        "scored_frames": pct.count,
        "perception_ms_median": round(float(np.median(result.perception_ms)), 3)
        if result.perception_ms
        else None,
        "wall_s": round(result.wall_s, 3),
        "interventions_at": [i.as_dict() for i in result.interventions],
    }


def head_metrics(runs: Sequence[dict[str, Any]], percentiles: Sequence[float]) -> dict[str, Any]:
    """One head over its runs (seeds): sums, the longest stretch, the mean percentile."""
    auto_s = sum(r["autonomous_s"] for r in runs)
    total_s = auto_s + sum(r["manual_s"] for r in runs)
    pct = summarise(percentiles)
    by_kind = Counter[str]()
    for r in runs:
        by_kind.update(r["by_kind"])
    return {
        "role": runs[0]["role"],
        "distance_m": round(sum(r["distance_m"] for r in runs), 3),
        "autonomy_pct": round(100.0 * auto_s / total_s, 3) if total_s > 0 else 0.0,
        "longest_stretch_m": max(r["longest_stretch_m"] for r in runs),
        "longest_stretch_s": max(r["longest_stretch_s"] for r in runs),
        "interventions": sum(r["interventions"] for r in runs),
        "major": sum(r["major"] for r in runs),
        "minor": sum(r["minor"] for r in runs),
        "driven_cost_percentile": None if np.isnan(pct.mean) else round(pct.mean, 3),
        "by_kind": {k: by_kind.get(k, 0) for k in KINDS},
        "completed": sum(bool(r["completed"]) for r in runs),
        "runs": len(runs),
    }


def table(heads: dict[str, dict[str, Any]]) -> str:
    """The comparison as text, one row per head (Table III's columns)."""
    cols = [
        ("distance_m", "distance m", "{:.1f}"),
        ("autonomy_pct", "autonomy %", "{:.1f}"),
        ("longest_stretch_m", "longest m", "{:.1f}"),
        ("longest_stretch_s", "longest s", "{:.1f}"),
        ("interventions", "interv.", "{}"),
        ("major", "major", "{}"),
        ("minor", "minor", "{}"),
        ("driven_cost_percentile", "driven cost", "{:.1f}"),
    ]
    width = max([len(n) for n in heads] + [4]) + 2
    lines = [f"{'head':<{width}}" + "".join(f"{title:>13}" for _, title, _ in cols)]
    for name, m in heads.items():
        cells = "".join(f"{('-' if m[k] is None else fmt.format(m[k])):>13}" for k, _, fmt in cols)
        role = "" if m["role"] == "head" else f"  ({m['role']})"
        lines.append(f"{name:<{width}}{cells}{role}")
    return "\n".join(lines)
