"""Where a job's seconds go: timestamped marks from the driver and every worker process.

Set ``FLINT_TIMELINE=/path/to/file`` (in the driver's environment, and in that of
``ray start`` for a standing cluster, whose workers inherit it) and every :func:`mark` appends
one line ``<unix time> <pid> <event>`` to that file; the first mark of each process also
writes when the process started (from ``/proc``), so a worker's start and imports show.
Unset (the default), :func:`mark` does nothing. :func:`report` lists a file's marks per
process, :func:`milestones` picks out the start-up and the end (``scripts/ray_overhead.sh``
prints them for every run).
"""

from __future__ import annotations

import os
import sys
import time
from collections import defaultdict

from flint.core.timing import process_age_s

ENV = "FLINT_TIMELINE"
_seen_pid: list[int] = []


def mark(event: str) -> None:
    """Append ``event`` with the time and this process's id (only where FLINT_TIMELINE is set)."""
    path = os.environ.get(ENV)
    if not path:
        return
    now = time.time()
    pid = os.getpid()
    lines = []
    if _seen_pid != [pid]:  # the first mark of this process (or of a forked child)
        _seen_pid[:] = [pid]
        age = process_age_s()
        if age is not None:
            lines.append(f"{now - age:.3f} {pid} process start\n")
    lines.append(f"{now:.3f} {pid} {event} [cpu {time.process_time():.2f} s]\n")
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, "".join(lines).encode())
    finally:
        os.close(fd)


def _read(path: str) -> list[tuple[float, int, str]]:
    rows = []
    with open(path) as f:
        for line in f:
            t, pid, event = line.rstrip("\n").split(" ", 2)
            rows.append((float(t), int(pid), event))
    return sorted(rows)


MILESTONES = {
    "ray connected": "driver: ray connected",
    "worker ready": "worker: setup done",
    "first frame": "features ",
    "fit done": "driver: fit of ",
    "last task end": "worker: task ",
    "done": "driver: done",
}
"""What :func:`milestones` reports: the first mark starting so (the last, for a task's end)."""


def milestones(path: str) -> dict[str, float]:
    """Seconds after the driver process started at which the job connected, its first worker
    was ready, the first frame went through the backbone, the fit ended, the last task ended
    and the driver was done (those that happened)."""
    rows = _read(path)
    driver = next(p for _, p, e in rows if e.startswith("driver"))
    t0 = next((t for t, p, e in rows if p == driver and e == "process start"), rows[0][0])
    found: dict[str, float] = {}
    for name, prefix in MILESTONES.items():
        times = [t - t0 for t, _, e in rows if e.startswith(prefix)]
        if name == "last task end":
            times = [
                t - t0
                for t, _, e in rows
                if e.startswith(prefix) and e.split(" [cpu")[0].endswith(" ends")
            ]
        if times:
            found[name] = max(times) if name == "last task end" else min(times)
    return found


def report(path: str) -> str:
    """The marks of ``path``, per process, in seconds after the first driver mark."""
    rows = _read(path)
    if not rows:
        return "(no marks)"
    t0 = min(t for t, _, e in rows if e != "process start")
    driver = next(p for _, p, e in rows if e.startswith("driver"))
    start = next((t for t, p, e in rows if p == driver and e == "process start"), t0)
    t0 = min(t0, start)
    by_pid: defaultdict[int, list[tuple[float, str]]] = defaultdict(list)
    for t, pid, event in rows:
        by_pid[pid].append((t - t0, event))
    out = []
    for pid in sorted(by_pid, key=lambda p: (p != driver, by_pid[p][0][0])):
        out.append(f"{'driver' if pid == driver else 'worker'} {pid}:")
        last = None
        for t, event in by_pid[pid]:
            step = "" if last is None else f" (+{t - last:.2f})"
            out.append(f"  {t:7.2f} s{step:>10}  {event}")
            last = t
    return "\n".join(out)


if __name__ == "__main__":  # python -c "...; print(report(FILE))" avoids runpy's warning
    print(report(sys.argv[1]))
