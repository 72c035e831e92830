"""``flint eval zero-shot`` and ``flint eval driven-cost``: trained heads measured the paper's ways.

Both load every head first (a checkpoint of another backbone, or no FLINT checkpoint at all, is
refused before any work), run the configured backbone once per frame for all heads, and merge
their results into ``<out>/eval.json`` with pictures beside it.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from flint.assemble import apply_process_options, build_plugin, top_level_options
from flint.core.command import Command
from flint.core.driven_cost import summarise
from flint.core.errors import ConfigError, require_options
from flint.core.hookspecs import Register, hookimpl
from flint.core.interfaces import Head
from flint.evaluate.figures import overlay_sheet, plot_curves
from flint.evaluate.heads import head_path, head_probabilities, load_heads
from flint.evaluate.options import DrivenCostOptions, ZeroShotOptions
from flint.evaluate.results import merge_eval
from flint.evaluate.tasks import (
    DrivenCostWork,
    EvalLive,
    LogScores,
    SequencePixels,
    ZeroShotWork,
    collapse_luts,
    merge_pixels,
    plain_config,
    sequence_spans,
)
from flint.evaluate.zero_shot import curves, pixel_metrics
from flint.executor import Outcome, Task, build_executor
from flint.io.outputs import check_writable
from flint.io.rellis3d import Rellis3D
from flint.label.runs import find_runs

__all__ = [
    "DrivenCostCommand",
    "DrivenCostOptions",
    "ZeroShotCommand",
    "ZeroShotOptions",
    "head_path",
    "head_probabilities",
    "load_heads",
]


# --- zero-shot ---------------------------------------------------------------------------------


class ZeroShotCommand(Command):
    """Pixel AUROC / AUPRC / IoU of heads on a RELLIS-3D-format dataset they never saw."""

    name = "eval zero-shot"
    help = "zero-shot pixel metrics (AUROC, AUPRC, IoU) of trained heads on RELLIS-3D-format data"
    config_name = "eval_zero_shot"
    options = ZeroShotOptions

    def run(self, cfg: Any) -> int:
        opts: ZeroShotOptions = top_level_options(ZeroShotOptions, cfg)
        require_options(
            "flint eval zero-shot",
            (0 <= opts.threshold <= 1, f"threshold must be in [0, 1], got {opts.threshold}"),
            (opts.pixels_per_frame >= 0, "pixels_per_frame must be 0 (all) or more"),
            (opts.max_frames >= 0, f"max_frames must be 0 (all) or more, got {opts.max_frames}"),
            (opts.overlays >= 0, f"overlays must be 0 or more, got {opts.overlays}"),
        )
        check_writable(opts.out, "out")
        apply_process_options(opts.log_level, opts.threads)
        if not opts.data:
            raise ConfigError("flint eval zero-shot needs data=<RELLIS-3D folder>")
        collapse_luts(opts.collapse)  # a bad collapse is refused before any work
        executor = build_executor(cfg.get("executor"), progress=opts.progress)
        work = ZeroShotWork(plain_config(cfg), frame_progress=opts.progress and executor.in_process)
        with executor:
            # a cluster's workers build their backbone and heads while this process builds its own
            executor.prepare(work)
            backbone = build_plugin(self.registry, "backbone", cfg.backbone)
            heads = load_heads(list(opts.heads), backbone)  # a bad head is refused before the data
            dataset = Rellis3D(opts.data, split=opts.split or None)
            total = min(len(dataset), opts.max_frames) if opts.max_frames else len(dataset)
            spans = sequence_spans(dataset, total)
            tasks = [Task(f"{seq}[{a}:{b}]", (a, b)) for seq, a, b in spans]
            t0 = time.perf_counter()
            live = EvalLive(self.registry, cfg, opts, backbone, heads)
            outcomes = executor.map(work, tasks, desc="zero-shot", state=live)
        seconds = time.perf_counter() - t0
        parts: list[SequencePixels] = [outcomes[t.key].value for t in tasks if outcomes[t.key].ok]
        pools = merge_pixels(parts)  # in frame order, whatever order the tasks ended in
        skipped = [why for part in parts for why in part.skipped]
        if "as_configured" not in pools:
            raise ConfigError(f"zero-shot: no sequence could be evaluated: {_failed(outcomes)}")
        sheet_rows = [row for part in parts for row in part.sheet][: opts.overlays]
        out = Path(opts.out)
        tables = {}
        for key, pool in pools.items():
            labels = pool.label_array()
            tables[key] = {
                h: pixel_metrics(pool.score_array(h), labels, opts.threshold) for h in heads
            }
        main = tables["as_configured"]
        figures = {}
        labels = pools["as_configured"].label_array()
        if labels.any() and not labels.all():
            c = {h: curves(pools["as_configured"].score_array(h), labels) for h in heads}
            figures["curves"] = str(
                plot_curves(c, main, out / "zero_shot_curves.png", f"zero-shot on {opts.data}")
            )
        if sheet_rows:
            figures["overlays"] = str(overlay_sheet(sheet_rows, out / "zero_shot_overlays.png"))
        baselines = _audit_baselines(opts.audit)
        table = {
            "data": str(opts.data),
            "split": opts.split or "all labelled",
            "frames": pools["as_configured"].frames,
            "skipped_frames": skipped,
            "pixels": len(labels),
            "traversable_share": round(float(labels.mean()), 4) if len(labels) else None,
            "threshold": opts.threshold,
            "collapse": opts.collapse,
            "metrics": tables,
            "baselines": baselines,
            "figures": figures,
            "seconds": round(seconds, 2),
            "upper_bound_heads": [h for h, head in heads.items() if _upper_bound(head)],
            "failed": _failed(outcomes),
        }
        merge_eval(out / "eval.json", "zero_shot", table, main)
        _print_zero_shot(table)
        if skipped:
            print(
                f"zero-shot: {len(skipped)} unreadable frame(s) left out "
                "(eval.json: zero_shot.skipped_frames)"
            )
        print(f"eval: {out / 'eval.json'}")
        return 1 if table["failed"] else 0


def _upper_bound(head: Head) -> bool:
    meta = getattr(head, "metadata", {}) or {}
    training = meta.get("training", {}) if isinstance(meta, dict) else {}
    return bool(isinstance(training, dict) and training.get("upper_bound"))


def _audit_baselines(path: str) -> dict[str, Any]:
    if not path:
        return {}
    try:
        audit = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"audit={path}: not a readable flint sim audit report ({exc})") from exc
    return {k: v for k, v in audit.items() if "baseline" in k or "auroc" in k}


def _print_zero_shot(table: dict[str, Any]) -> None:
    for key, rows in table["metrics"].items():
        print(
            f"zero-shot ({key.replace('_', ' ')}), {table['frames']} frames, {table['pixels']} pixels:"
        )
        print(f"  {'head':<12}{'AUROC':>9}{'AUPRC':>9}{'AUPRC-not':>11}{'IoU':>8}")
        for head, m in rows.items():
            cells = "".join(
                f"{_f(m[k]):>{w}}"
                for k, w in (("auroc", 9), ("auprc", 9), ("auprc_not", 11), ("iou", 8))
            )
            mark = " (upper bound: oracle labels)" if head in table["upper_bound_heads"] else ""
            print(f"  {head:<12}{cells}{mark}")


def _f(v: Any) -> str:
    return "-" if v is None else f"{v:.3f}"


# --- driven cost -------------------------------------------------------------------------------


class DrivenCostCommand(Command):
    """The driven-cost percentile (paper eq. 1) of heads on recorded logs."""

    name = "eval driven-cost"
    help = "driven-cost percentile of trained heads on logs (0: the driven path is the cheapest)"
    config_name = "eval_driven_cost"
    options = DrivenCostOptions

    def run(self, cfg: Any) -> int:
        opts: DrivenCostOptions = top_level_options(DrivenCostOptions, cfg)
        require_options(
            "flint eval driven-cost",
            (opts.horizon_s > 0, f"horizon_s must be > 0 seconds, got {opts.horizon_s}"),
            (opts.alternatives >= 1, f"alternatives must be 1 or more, got {opts.alternatives}"),
            (opts.every >= 1, f"every must be 1 or more, got {opts.every}"),
            (opts.max_frames >= 0, f"max_frames must be 0 (all) or more, got {opts.max_frames}"),
            (0 <= opts.tie_weight <= 1, f"tie_weight must be in [0, 1], got {opts.tie_weight}"),
        )
        check_writable(opts.out, "out")
        apply_process_options(opts.log_level, opts.threads)
        if opts.data is None:
            raise ConfigError("flint eval driven-cost needs data=<folder of logs>")
        unknown = set(opts.baselines) - {"random", "ground_truth"}
        if unknown:
            raise ConfigError(f"baselines: unknown {sorted(unknown)} (random, ground_truth)")
        runs = find_runs(opts.data if isinstance(opts.data, str) else list(opts.data))
        executor = build_executor(cfg.get("executor"), progress=opts.progress)
        work = DrivenCostWork(
            plain_config(cfg), frame_progress=opts.progress and executor.in_process
        )
        with executor:
            executor.prepare(work, tasks=len(runs))  # as in zero-shot
            backbone = build_plugin(self.registry, "backbone", cfg.backbone)
            heads = load_heads(list(opts.heads), backbone)
            live = EvalLive(self.registry, cfg, opts, backbone, heads)
            outcomes = executor.map(
                work, [Task(r.name, r) for r in runs], desc="driven-cost", state=live
            )
        per_log: dict[str, LogScores] = {
            r.name: outcomes[r.name].value for r in runs if outcomes[r.name].ok
        }
        table = _driven_table(per_log, heads, opts)
        table["failed"] = _failed(outcomes)
        merge_eval(
            Path(opts.out) / "eval.json",
            "driven_cost",
            table,
            {h: {"driven_cost_percentile": table["heads"][h]["mean"]} for h in heads},
        )
        _print_driven(table)
        print(f"eval: {Path(opts.out) / 'eval.json'}")
        return 1 if table["failed"] else 0


def _failed(outcomes: dict[str, Outcome]) -> dict[str, str]:
    """Task key -> the message of the bad input it failed on (printed, and in eval.json)."""
    failed = {k: str(o.error) for k, o in outcomes.items() if not o.ok}
    for key, message in failed.items():
        print(f"FAILED {key}: {message}")
    return failed


def _driven_table(
    logs_scores: dict[str, LogScores], heads: dict[str, Head], opts: DrivenCostOptions
) -> dict[str, Any]:
    per_log = {log: s.scores for log, s in logs_scores.items()}
    ms = [m for s in logs_scores.values() for m in s.ms]
    rss = max((s.peak_rss_mb for s in logs_scores.values()), default=0.0)
    names = list(next(iter(per_log.values())).keys()) if per_log else list(heads)
    reference = opts.reference or (next(iter(heads)) if heads else "")
    rows: dict[str, Any] = {}
    for name in names:
        logs = {log: summarise(v[name]) for log, v in per_log.items()}
        frames = [p for v in per_log.values() for p in v[name]]
        overall = summarise(frames)
        beats = sum(
            1
            for log, s in logs.items()
            if name != reference
            and np.isfinite(s.mean)
            and s.mean < summarise(per_log[log][reference]).mean
        )
        rows[name] = {
            "mean": None if not np.isfinite(overall.mean) else round(float(overall.mean), 3),
            "frames": overall.count,
            "per_log": {
                log: (None if not np.isfinite(s.mean) else round(float(s.mean), 3))
                for log, s in logs.items()
            },
            "beats_reference_logs": None if name == reference else beats,
            "baseline": name not in heads,
        }
    return {
        "data": [str(k) for k in per_log],
        "horizon_s": opts.horizon_s,
        "alternatives": opts.alternatives,
        "every": opts.every,
        "tie_weight": opts.tie_weight,
        "reference": reference,
        "ms_per_frame": round(float(np.median(ms)), 2) if ms else None,
        "peak_rss_mb": rss,
        "heads": rows,
    }


def _print_driven(table: dict[str, Any]) -> None:
    print(
        f"driven-cost percentile (0 = the driven path was the cheapest; 50 = random), horizon "
        f"{table['horizon_s']} s, {table['alternatives']} alternatives, reference {table['reference']}:"
    )
    print(f"  {'head':<14}{'mean':>8}{'frames':>8}{'beats ref':>11}")
    for name, r in table["heads"].items():
        beats = (
            "-"
            if r["beats_reference_logs"] is None
            else f"{r['beats_reference_logs']}/{len(r['per_log'])}"
        )
        kind = " (baseline)" if r["baseline"] else ""
        print(f"  {name:<14}{_f(r['mean']):>8}{r['frames']:>8}{beats:>11}{kind}")
    print(
        f"  {_f(table['ms_per_frame'])} ms per frame (backbone and every head, median), "
        f"peak memory {table['peak_rss_mb']} MB"
    )


@hookimpl
def register_commands(register: Register) -> None:
    register(ZeroShotCommand)
    register(DrivenCostCommand)
