"""``flint run``: a source's frames through the backbone and every head into costmaps and sinks."""

from __future__ import annotations

import json
import signal
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flint.assemble import (
    apply_process_options,
    build_config_for,
    build_group,
    build_plugin,
    top_level_options,
)
from flint.config import config_groups
from flint.core.command import Command
from flint.core.errors import ConfigError, OutputError
from flint.core.heads import resolve_precision
from flint.core.hookspecs import Register, hookimpl
from flint.core.interfaces import Backbone
from flint.core.interrupts import Interrupted
from flint.core.ipm import GridSpec
from flint.core.pipeline import Pipeline, RunSummary, check_run_counts
from flint.core.threads import available_cpus
from flint.io.outputs import check_writable, output_error
from flint.io.rosbag2_sink import record_live_sinks
from flint.plugins.backbones.runtime import runtime_of


@dataclass
class RunOptions:
    """The top-level options of ``flint run`` (the groups source, backbone, head, strategy,
    sink and costmap are configured in their own nodes)."""

    out: str = "runs/${now:%Y%m%d-%H%M%S}"
    """Output folder of this run (sinks write below it, plus summary.json)."""
    batch_size: int = 1
    """Frames per backbone pass when replaying (live sources always use 1)."""
    max_frames: int = 0
    """Stop after this many frames (0 = all)."""
    head_precision: str = "auto"
    """Precision of the fused MLP heads: fp32; bf16 (2.5-3x faster on CPUs with AMX or
    AVX512-BF16, probabilities within ~0.002; much slower elsewhere); int8 (about 2x faster
    on CPUs with VNNI or AMX, probabilities up to ~0.06 from fp32's: opt-in); auto = bf16
    where this CPU has those bf16 units, else fp32. See docs/speed.md."""
    prefetch: int = -1
    """Decode and preprocess this many frames ahead on another thread (replay only; 0 = off;
    -1 = auto: 2 when the overlap is on, else off)."""
    overlap: str = "auto"
    """Run heads, IPM and sinks of frame i on a second thread while the backbone encodes frame
    i+1: true, false, or auto (on where the backbone runs on OpenVINO, whose thread pool
    shares the cores well, and this process has two or more CPUs; off on eager PyTorch, whose
    threads wait for each other; see docs/speed.md)."""
    threads: int = 0
    """torch intra-op threads; 0 = auto: the CPUs this process may use (taskset, cpusets,
    cgroup quota), fewer while other processes keep some of them busy (re-decided twice
    a second; docs/speed.md, "A shared CPU"), and one beside a backbone on OpenVINO, whose
    own pool takes the cores (torch then only preprocesses and runs the heads). A number
    fixes the count."""
    progress: bool = True
    """Show a progress bar."""
    log_level: str = "INFO"
    """Python logging level."""


class RunCommand(Command):
    """Estimate traversability for every frame of a source and write costmaps to the sinks."""

    name = "run"
    help = "run the backbone and heads on a source (bag, live) and publish/write costmaps"
    config_name = "run"
    options = RunOptions

    def run(self, cfg: Any) -> int:
        opts: RunOptions = top_level_options(RunOptions, cfg)
        resolve_precision(opts.head_precision)  # a bad value fails before anything is loaded
        overlap_choice(opts.overlap)
        check_run_counts(
            batch_size=opts.batch_size, max_frames=opts.max_frames, prefetch=opts.prefetch
        )
        out = check_writable(opts.out, "out")  # before anything is opened or created
        governor = apply_process_options(opts.log_level, opts.threads)
        reg = self.registry
        heads = build_group(reg, "head", cfg)
        strategies = build_group(reg, "strategy", cfg)
        if not heads and not strategies:
            options = ", ".join(sorted(n for n, _ in config_groups(reg).get("head", [])))
            raise ConfigError(
                f"no head configured: add one with +head=<name> (options: {options or 'none'})"
            )
        grid = build_config_for(GridSpec, cfg.costmap)
        source = build_plugin(reg, "source", cfg.source)
        source.preflight()  # a wrong path or topic fails before the backbone's compile
        sinks = record_live_sinks(list(build_group(reg, "sink", cfg).values()))
        for sink in sinks:
            sink.preflight()  # an output path that cannot be written, the same
        backbone = build_plugin(reg, "backbone", cfg.backbone)
        pipeline = Pipeline(
            backbone,
            heads,
            grid,
            sinks,
            strategies,
            head_precision=opts.head_precision,
            threads=governor,
        )
        overlap, why = overlap_for(opts.overlap, backbone)
        prefetch = opts.prefetch if opts.prefetch >= 0 else (2 if overlap else 0)
        summary = pipeline.run(
            source,
            batch_size=opts.batch_size,
            max_frames=opts.max_frames,
            progress=opts.progress,
            prefetch=prefetch,
            overlap=overlap,
        )
        summary.overlap = f"overlap {'on' if overlap else 'off'} ({why}), prefetch {prefetch}"
        summary.backbone_runtime = runtime_of(backbone)
        summary.threads = governor.describe() if governor else str(opts.threads)
        print(summary.table())
        write_summary(out, summary)
        if summary.error:
            raise OutputError(summary.error)
        if summary.interrupted:
            return Interrupted(signal.Signals[summary.signal]).exit_code
        return 0 if summary.frames else 1


def overlap_choice(value: object) -> bool | None:
    """``overlap=`` as True, False or None (auto); anything else is a ConfigError."""
    text = str(value).strip().lower()
    if text == "auto":
        return None
    if text in ("true", "false"):
        return text == "true"
    raise ConfigError(f"overlap must be auto, true or false, got {value!r}")


def overlap_for(value: object, backbone: Backbone) -> tuple[bool, str]:
    """Whether to overlap the post-backbone stages with the backbone, and why.

    Decided from what the backbone runs on and the CPUs this process may use, never by timing
    (docs/speed.md, "Threads and overlapping the second core")."""
    choice = overlap_choice(value)
    if choice is not None:
        return choice, "as asked"
    runtime = runtime_of(backbone)
    cpus = available_cpus()
    if cpus < 2:
        return False, "auto: one CPU"
    if runtime.startswith("openvino"):
        return True, f"auto: the backbone runs on OpenVINO, {cpus} CPUs"
    return (
        False,
        f"auto: the backbone runs on {runtime.split(' ')[0]}, whose threads fight a second one",
    )


def write_summary(out: Path, summary: RunSummary) -> None:
    """``<out>/summary.json``, the folder made now (nothing is created for a run that fails
    before it starts)."""
    path = out / "summary.json"
    try:
        out.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(summary.as_dict(), indent=2))
    except OSError as exc:
        raise output_error(path, exc) from exc
    print(f"summary: {path}")


@hookimpl
def register_commands(register: Register) -> None:
    register(RunCommand)
