"""``flint bench``: the command of the speed harness (the measuring is in :mod:`flint.bench`)."""

from __future__ import annotations

import logging
from typing import Any

from flint.assemble import write_report
from flint.bench.options import BenchOptions
from flint.core.command import Command
from flint.core.hookspecs import Register, hookimpl


class BenchCommand(Command):
    """Time every stage of the per-frame path on synthetic frames, per backbone runtime."""

    name = "bench"
    help = (
        "per-stage latency, frames/s and backbone GFLOP/s vs this machine's fp32 matmul, on "
        "synthetic frames with random heads (runtime=[eager,openvino_bf16] compares runtimes)"
    )
    config_name = "bench"
    options = BenchOptions

    def run(self, cfg: Any) -> int:
        from flint.bench.harness import run_bench
        from flint.bench.report import format_report, report

        logging.basicConfig(level=cfg.log_level, format="%(levelname)s %(name)s: %(message)s")
        rep = report(run_bench(self.registry, cfg))
        print(format_report(rep))
        if cfg.out:
            write_report(cfg.out, rep)
        return 0 if all(v["cosine_ok"] for v in rep["variants"].values()) else 1


@hookimpl
def register_commands(register: Register) -> None:
    register(BenchCommand)
