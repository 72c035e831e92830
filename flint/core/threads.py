"""How many intra-op threads torch should use now, on a CPU that other processes share.

torch's OpenMP pool splits every operator statically over its threads, and its idle threads
spin. When another process takes one of two cores, every operator waits for the thread that
was descheduled: on the 2-core development machine two threads then ran 4-50x slower than
one (docs/speed.md, "A shared CPU"). The fix that works from inside a running process is
the thread count: :class:`ThreadGovernor` measures how much of this process's CPUs other
processes used over the last half second (kernel counters, not a timing probe) and gives
torch only the cores left over, re-deciding at most twice a second.

(``OMP_WAIT_POLICY=PASSIVE`` helps as much for a fixed count, but GNU OpenMP reads it once,
when torch is imported, so FLINT cannot set it for itself; the README says how to set it.)
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import torch

log = logging.getLogger(__name__)

RAISE_BELOW = 0.35
"""Take one more core back when others use less than this share of it."""
LOWER_ABOVE = 0.6
"""Give a core up when others use more than this share of it."""


def available_cpus() -> int:
    """CPUs this process may run on: its affinity mask (taskset, cpusets), capped by a cgroup
    CPU quota (``docker --cpus``) where one is set."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    quota = _cgroup_quota()
    return max(1, min(cpus or 1, math.ceil(quota) if quota else cpus or 1))


def _cgroup_quota() -> float | None:
    """CPUs granted by the cgroup v2 ``cpu.max`` of this process, or None (no limit)."""
    try:
        text = Path("/sys/fs/cgroup/cpu.max").read_text().split()
    except OSError:
        return None
    if len(text) != 2 or text[0] == "max":
        return None
    return float(text[0]) / float(text[1])


def threads_for(cpus: int, others: float, current: int) -> int:
    """Threads for ``cpus`` usable CPUs of which other processes keep ``others`` busy (in
    cores), with hysteresis around ``current`` so a short burst does not flip the count."""
    keep = cpus - others
    up = math.floor(keep + RAISE_BELOW)
    down = math.floor(keep + LOWER_ABOVE)
    target = current
    if up > current:
        target = up
    elif down < current:
        target = down
    return max(1, min(cpus, target))


@dataclass
class CpuSample:
    """Busy seconds of the CPUs this process may use, this process's CPU seconds, wall time."""

    busy_s: float
    own_s: float
    wall_s: float


def sample_cpu(cpus: set[int] | None = None) -> CpuSample | None:
    """Kernel counters now (``/proc/stat``), or None where they cannot be read."""
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    mask = cpus if cpus is not None else _affinity()
    try:
        with open("/proc/stat") as fh:
            lines = fh.read().splitlines()
    except OSError:
        return None
    busy = 0
    for line in lines:
        name, *values = line.split()
        if not name.startswith("cpu") or name == "cpu" or int(name[3:]) not in mask:
            continue
        # user nice system idle iowait irq softirq steal: all but idle and iowait are busy
        # (steal: the hypervisor gave the core to someone else).
        v = [int(x) for x in values[:8]]
        busy += v[0] + v[1] + v[2] + v[5] + v[6] + v[7]
    return CpuSample(busy / tick, time.process_time(), time.monotonic())


def _affinity() -> set[int]:
    if hasattr(os, "sched_getaffinity"):
        return set(os.sched_getaffinity(0))
    return set(range(os.cpu_count() or 1))


def others_busy(before: CpuSample, after: CpuSample) -> float:
    """Cores other processes kept busy between two samples (this process's own time left
    out, its spinning threads included)."""
    wall = after.wall_s - before.wall_s
    if wall <= 0:
        return 0.0
    return max(0.0, (after.busy_s - before.busy_s) - (after.own_s - before.own_s)) / wall


@contextmanager
def torch_threads(count: int) -> Iterator[None]:
    """torch's intra-op threads set to ``count`` on this thread for the block, then restored.

    For work of many small operators (loading and folding a network's weights) or work that
    must add in a fixed order (a fit that has to repeat bit for bit): one thread is as fast
    there when the cores are free and several times faster when another process holds one.
    """
    before = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class ThreadGovernor:
    """Calls ``torch.set_num_threads`` with the cores other processes leave free.

    Call it (no arguments) on every thread that runs torch work, before that work: torch's
    thread count belongs to the calling thread. It re-samples the CPU at most every
    ``interval_s`` and is otherwise a compare of two integers.
    """

    def __init__(
        self,
        cpus: int | None = None,
        *,
        interval_s: float = 0.5,
        sampler: Callable[[], CpuSample | None] = sample_cpu,
    ) -> None:
        self.cpus = cpus or available_cpus()
        self.interval_s = interval_s
        self.threads = self.cpus
        self.torch_cap = 0
        """At most this many torch threads whatever the cores free (0: no cap). A pipeline
        whose backbone runs on a thread pool of its own (OpenVINO) sets 1: torch then only
        preprocesses and runs the heads, and its idle OpenMP threads would spin on the cores
        that pool needs (docs/speed.md, eighth pass)."""
        self.changes = 0
        self._sampler = sampler
        self._resampling = threading.Lock()
        """Held by the one thread re-sampling: the pipeline's threads call the governor at the
        same moments, and two samples microseconds apart read as dozens of busy cores (one
        clock tick over no time), which dropped the count to one for nothing."""
        self._last = sampler()
        if self._last is None:
            log.info("threads: /proc/stat is not readable; using %d threads", self.cpus)

    def __call__(self) -> int:
        """The cores free for this process now; torch's thread count on the calling thread is
        set to that, or to :attr:`torch_cap` if lower."""
        self._resample()
        count = min(self.threads, self.torch_cap) if self.torch_cap > 0 else self.threads
        if torch.get_num_threads() != count:
            torch.set_num_threads(count)
        return self.threads

    def _resample(self) -> None:
        if self._last is None or self.cpus == 1:
            return
        if time.monotonic() - self._last.wall_s < self.interval_s:
            return
        if not self._resampling.acquire(blocking=False):
            return  # another thread is re-sampling: keep the count it is deciding
        try:
            self._resample_locked()
        finally:
            self._resampling.release()

    def _resample_locked(self) -> None:
        last = self._last
        if last is None or time.monotonic() - last.wall_s < self.interval_s:
            return  # re-sampled by another thread since this one looked
        sample = self._sampler()
        if sample is None:
            return
        others = others_busy(last, sample)
        self._last = sample
        threads = threads_for(self.cpus, others, self.threads)
        if threads != self.threads:
            log.info(
                "threads: %d -> %d (other processes use %.1f of %d cores)",
                self.threads,
                threads,
                others,
                self.cpus,
            )
            self.threads = threads
            self.changes += 1

    def describe(self) -> str:
        cap = f"; torch {self.torch_cap} beside the backbone's own pool" if self.torch_cap else ""
        return f"auto ({self.threads} of {self.cpus} CPUs now, {self.changes} changes{cap})"
