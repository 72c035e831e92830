"""Per-stage wall-clock timing for the run summary and ``flint bench``."""

from __future__ import annotations

import os
import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np


def process_age_s() -> float | None:
    """Seconds since this process was started (the command's launch, imports included), from
    the kernel's record of its start; None where there is no ``/proc``."""
    try:
        stat = Path("/proc/self/stat").read_text()
        uptime = float(Path("/proc/uptime").read_text().split()[0])
    except (OSError, ValueError):
        return None
    # field 22, counted after the parenthesised command name (which may hold spaces)
    start_ticks = int(stat.rsplit(")", 1)[1].split()[19])
    return uptime - start_ticks / os.sysconf("SC_CLK_TCK")


class StageTimer:
    """Collects durations per named stage; ``with timer("backbone"): ...``."""

    def __init__(self) -> None:
        self.samples: dict[str, list[float]] = defaultdict(list)

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.samples[stage].append(time.perf_counter() - t0)

    def add(self, stage: str, seconds: float) -> None:
        self.samples[stage].append(seconds)

    def summary_ms(self) -> dict[str, dict[str, float]]:
        """Per stage: count, mean, median, p95, min and total, in milliseconds."""
        out: dict[str, dict[str, float]] = {}
        for stage, values in self.samples.items():
            v = np.asarray(values) * 1e3
            out[stage] = {
                "count": float(len(v)),
                "mean": float(v.mean()),
                "median": float(np.median(v)),
                "p95": float(np.percentile(v, 95)),
                "min": float(v.min()),
                "total": float(v.sum()),
            }
        return out


def format_table(rows: list[list[str]], header: list[str]) -> str:
    """A plain fixed-width text table."""
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))
    body = [
        "  ".join(
            str(c).rjust(w) if i else str(c).ljust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in rows
    ]
    return "\n".join([line, "  ".join("-" * w for w in widths), *body])
