"""``flint report``: one self-contained HTML page of an experiment (labels, training, evaluation,
closed loop)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flint.assemble import top_level_options
from flint.core.command import Command
from flint.core.errors import ConfigError
from flint.core.hookspecs import Register, hookimpl
from flint.evaluate.report import build_report
from flint.io.outputs import check_writable, output_error


@dataclass
class ReportOptions:
    """The options of ``flint report``."""

    labels: str = ""
    """A flint label output folder ("" = none)."""
    heads: str = ""
    """A folder of trained heads and their .json training reports ("" = none)."""
    eval: str = ""
    """A flint eval output folder with eval.json ("" = none)."""
    arena: str = ""
    """A flint arena output folder with arena.json ("" = none)."""
    pictures: list[str] = field(default_factory=list)
    """More pictures to embed (costmaps, overlays of a run)."""
    title: str = "FLINT report"
    """The page title."""
    out: str = "report.html"
    """The HTML file to write."""


class ReportCommand(Command):
    """Write the HTML report of an experiment."""

    name = "report"
    help = "one self-contained HTML page of labels, training and evaluation results"
    config_name = "report"
    options = ReportOptions

    def run(self, cfg: Any) -> int:
        opts: ReportOptions = top_level_options(ReportOptions, cfg)
        folders = {
            k: Path(v).expanduser() if v else None
            for k, v in (
                ("labels", opts.labels),
                ("heads", opts.heads),
                ("eval", opts.eval),
                ("arena", opts.arena),
            )
        }
        missing = [f"{k}={p}" for k, p in folders.items() if p is not None and not p.is_dir()]
        if missing:
            raise ConfigError(f"not a folder: {', '.join(missing)}")
        if not any(folders.values()) and not opts.pictures:
            raise ConfigError("nothing to report: pass labels=, heads=, eval=, arena= or pictures=")
        check_writable(opts.out, "out", folder=False)
        page = build_report(
            folders["labels"],
            folders["heads"],
            folders["eval"],
            [Path(p) for p in opts.pictures],
            opts.title,
            folders["arena"],
        )
        out = Path(opts.out)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(page)
        except OSError as exc:
            raise output_error(out, exc) from exc
        print(f"report: {out}")
        return 0


@hookimpl
def register_commands(register: Register) -> None:
    register(ReportCommand)
