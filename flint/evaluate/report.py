"""The report: one self-contained HTML page of a whole experiment, readable offline.

Tables of the labels (counts, precision and coverage against ground truth), the heads' training,
the zero-shot metrics (both mud / puddle collapses, with the difficulty baselines beside them) and
the driven-cost percentiles; the pictures (label figure, curves, overlays, costmaps) embedded as
data URIs; and the paper's two claims checked on this data, stated whichever way they come out.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

from flint.label.store import read_json

RERUN = "rerun the command that wrote it, or leave its folder out of the report"

LOADED_SCRIPT = """<script>
window.addEventListener('load', () => {
  const imgs = [...document.images];
  document.body.dataset.images = imgs.length;
  document.body.dataset.loaded = imgs.filter(i => i.complete && i.naturalWidth > 0).length;
  document.body.dataset.tables = document.querySelectorAll('table').length;
});
</script>"""
"""Counts what the browser could show (a test reads them back from the rendered DOM)."""


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    kind = "jpeg" if path.suffix.lower() in (".jpg", ".jpeg") else "png"
    return f'<figure><img alt="{html.escape(alt)}" src="data:image/{kind};base64,{data}"><figcaption>{html.escape(alt)}</figcaption></figure>'


def _cell(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.3f}"
    if isinstance(v, dict):
        return html.escape(", ".join(f"{k}: {w}" for k, w in v.items())) or "–"
    return html.escape(str(v))


def table(rows: dict[str, dict[str, Any]], columns: list[str], first: str) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in [first, *columns])
    body = "".join(
        "<tr><td>"
        + html.escape(name)
        + "</td>"
        + "".join(f"<td>{_cell(r.get(c))}</td>" for c in columns)
        + "</tr>"
        for name, r in rows.items()
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def claims(zero_shot: dict[str, dict[str, Any]]) -> list[str]:
    """The paper's claims, tested on these zero-shot figures (stated either way)."""
    out = []
    auroc: dict[str, float] = {
        h: float(m["auroc"]) for h, m in zero_shot.items() if m.get("auroc") is not None
    }
    if "traj" in auroc:
        for h in ("sam3", "stego"):
            if h in auroc:
                verdict = "holds" if auroc[h] > auroc["traj"] else "does not hold"
                out.append(
                    f"Propagation beats the corridor alone ({h} vs traj): {verdict} here "
                    f"(zero-shot AUROC {auroc[h]:.3f} vs {auroc['traj']:.3f})."
                )
    if "hltm" in auroc and len(auroc) > 1:
        best = max(auroc, key=lambda h: auroc[h])
        verdict = "holds" if best == "hltm" else f"does not hold ({best} leads)"
        out.append(f"Human labels lead zero-shot: {verdict} (AUROC {auroc[best]:.3f}).")
    return out


def render(sections: list[tuple[str, str]], title: str) -> str:
    style = (
        "body{font-family:sans-serif;max-width:1300px;margin:2em auto;color:#222}"
        "table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid #bbb;"
        "padding:3px 8px;text-align:right}td:first-child,th:first-child{text-align:left}"
        "img{max-width:100%}figure{margin:0.5em 0}figcaption{color:#666;font-size:90%}"
    )
    body = "".join(f"<h2>{html.escape(t)}</h2>{content}" for t, content in sections)
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{style}</style></head><body><h1>{html.escape(title)}</h1>{body}{LOADED_SCRIPT}</body></html>"
    )


def build_report(
    labels: Path | None,
    heads: Path | None,
    evaluation: Path | None,
    pictures: list[Path],
    title: str,
    arena: Path | None = None,
) -> str:
    """The report of an experiment from its output folders (each optional)."""
    sections: list[tuple[str, str]] = []
    if labels is not None and (labels / "summary.json").is_file():
        summary = read_json(labels / "summary.json", RERUN)
        cols = [
            "frames",
            "positive",
            "negative",
            "abstain",
            "positive_precision",
            "negative_precision",
            "coverage",
            "upper_bound",
        ]
        content = table(summary["strategies"], cols, "strategy")
        content += f"<p>Runs: {html.escape(json.dumps(summary['split']))}; seconds: {_cell(summary['seconds'])}</p>"
        for fig in (
            sorted((labels / "figures").glob("*.png")) if (labels / "figures").is_dir() else []
        ):
            content += _img(fig, f"label figure: {fig.stem}")
        sections.append(("Labels from driving", content))
    if heads is not None and heads.is_dir():
        rows = {p.stem: read_json(p, RERUN) for p in sorted(heads.glob("*.json"))}
        if rows:
            sections.append(
                (
                    "Training",
                    table(
                        rows,
                        [
                            "best_epoch",
                            "val_auroc",
                            "val_loss",
                            "seconds",
                            "upper_bound",
                            "train_runs",
                            "val_runs",
                        ],
                        "head",
                    ),
                )
            )
    if evaluation is not None and (evaluation / "eval.json").is_file():
        ev = read_json(evaluation / "eval.json", RERUN)
        zs = ev.get("zero_shot")
        if zs:
            content = f"<p>Data: {html.escape(zs['data'])}, {zs['frames']} frames, traversable share {_cell(zs['traversable_share'])}.</p>"
            for key, rows in zs["metrics"].items():
                content += f"<h3>{html.escape(key.replace('_', ' '))}</h3>" + table(
                    rows, ["auroc", "auprc", "auprc_not", "iou"], "head"
                )
            if zs.get("baselines"):
                content += (
                    "<h3>Difficulty baselines (flint sim audit)</h3><pre>"
                    + html.escape(json.dumps(zs["baselines"], indent=1))
                    + "</pre>"
                )
            found = claims(zs["metrics"]["as_configured"])
            if found:
                content += (
                    "<h3>The paper's claims on this data</h3><ul>"
                    + "".join(f"<li>{html.escape(c)}</li>" for c in found)
                    + "</ul>"
                )
            for name, fig in zs.get("figures", {}).items():
                if Path(fig).is_file():
                    content += _img(Path(fig), f"zero-shot {name}")
            sections.append(("Zero-shot", content))
        dc = ev.get("driven_cost")
        if dc:
            content = f"<p>Horizon {dc['horizon_s']} s, {dc['alternatives']} alternatives, reference {html.escape(dc['reference'])}, {_cell(dc.get('ms_per_frame'))} ms per frame, peak memory {dc['peak_rss_mb']} MB. 0: the driven path was the cheapest; 50: random.</p>"
            content += table(
                dc["heads"], ["mean", "frames", "beats_reference_logs", "baseline"], "head"
            )
            sections.append(("Driven-cost percentile", content))
    if arena is not None and (arena / "arena.json").is_file():
        sections.append(("Closed loop (flint arena)", arena_section(arena)))
    extra = "".join(_img(p, p.stem) for p in pictures if p.is_file())
    if extra:
        sections.append(("Pictures", extra))
    return render(sections, title)


def arena_section(arena: Path) -> str:
    """The arena's table (like the paper's Table III) and its trajectory pictures."""
    report = read_json(arena / "arena.json", RERUN)
    seeds = ", ".join(str(s) for s in report["seeds"])
    content = (
        f"<p>World {html.escape(str(report['world']))}, route {html.escape(str(report['route']))}"
        f" ({_cell(report['route_m'])} m), seeds {html.escape(seeds)}; planner "
        f"{html.escape(str(report['planner'].get('name')))}; CPU {html.escape(str(report['cpu']))}."
        " Same world, route and seeds for every head; ground_truth and constant are the upper "
        "and lower bounds. Major: the head called the hazard traversable.</p>"
    )
    content += table(report["heads"], ["role", *report["keys"], "completed"], "head")
    for fig in sorted(arena.glob("trajectories_seed*.png")):
        content += _img(fig, f"arena trajectories, {fig.stem.split('_')[-1]}")
    return content
