"""The automatic thread count (``threads=0``): fewer torch threads while other processes keep
cores busy, all of them when they leave; decided from kernel counters, not from timings."""

from __future__ import annotations

import pytest
import torch

from flint.assemble import set_threads
from flint.core.threads import (
    CpuSample,
    ThreadGovernor,
    available_cpus,
    others_busy,
    sample_cpu,
    threads_for,
)


@pytest.mark.parametrize(
    ("cpus", "others", "current", "expected"),
    [
        (2, 0.0, 2, 2),  # idle machine: every core
        (2, 1.0, 2, 1),  # one busy competitor takes a core
        (2, 0.5, 2, 2),  # half a core: keep both (hysteresis)
        (2, 0.5, 1, 1),  # ... and do not take it back either
        (2, 0.2, 1, 2),  # the competitor left
        (2, 3.0, 2, 1),  # never below one
        (8, 2.9, 8, 5),
        (1, 0.0, 1, 1),
    ],
)
def test_threads_follow_what_other_processes_leave(
    cpus: int, others: float, current: int, expected: int
) -> None:
    assert threads_for(cpus, others, current) == expected


def test_own_cpu_time_is_not_counted_as_someone_elses() -> None:
    before = CpuSample(busy_s=10.0, own_s=5.0, wall_s=100.0)
    after = CpuSample(busy_s=12.0, own_s=6.0, wall_s=101.0)  # 2 busy core-seconds, 1 ours
    assert others_busy(before, after) == pytest.approx(1.0)


class _Clock:
    """A scripted sampler: other processes' busy cores per interval."""

    def __init__(self, others: list[float]) -> None:
        self.others = others
        self.sample = CpuSample(0.0, 0.0, 0.0)

    def __call__(self) -> CpuSample:
        busy = self.others.pop(0) if self.others else 0.0
        s = self.sample
        self.sample = CpuSample(s.busy_s + busy, s.own_s, s.wall_s + 1.0)
        return self.sample


def test_the_governor_sets_torch_threads_on_the_calling_thread() -> None:
    before = torch.get_num_threads()
    try:
        clock = _Clock([0.0, 1.0, 1.0, 0.0])  # the first is the baseline sample
        governor = ThreadGovernor(2, interval_s=0.0, sampler=clock)
        assert governor() == 1 and torch.get_num_threads() == 1  # a competitor appeared
        assert governor() == 1
        assert governor() == 2 and torch.get_num_threads() == 2  # it left
        assert governor.changes == 2 and "2 of 2 CPUs" in governor.describe()
    finally:
        torch.set_num_threads(before)


def test_without_kernel_counters_the_count_stays_fixed() -> None:
    governor = ThreadGovernor(2, interval_s=0.0, sampler=lambda: None)
    assert governor() == 2 and governor() == 2


def test_set_threads_fixes_a_count_or_returns_the_governor() -> None:
    before = torch.get_num_threads()
    try:
        assert set_threads(1) is None and torch.get_num_threads() == 1
        governor = set_threads(0)
        assert isinstance(governor, ThreadGovernor)
        assert governor.cpus == available_cpus() == torch.get_num_threads()
    finally:
        torch.set_num_threads(before)


def test_this_machine_has_kernel_counters() -> None:
    sample = sample_cpu()
    if sample is None:
        pytest.skip("no /proc/stat here")
    assert sample.busy_s > 0 and sample.wall_s > 0


def test_the_pipeline_asks_for_the_thread_count_before_each_batch_on_each_thread() -> None:
    import threading

    from flint.core.ipm import GridSpec
    from flint.core.pipeline import Pipeline
    from flint.testing import FakeBackbone, ListFrameSource, make_frame, random_head

    calls: list[str] = []

    def threads() -> int:
        calls.append(threading.current_thread().name)
        return 1

    backbone = FakeBackbone()
    pipe = Pipeline(
        backbone,
        {"h": random_head(backbone)},
        GridSpec(x_max=4.0, y_min=-2.0, y_max=2.0),
        threads=threads,
    )
    frames = [make_frame(i, seed=i) for i in range(3)]
    assert pipe.run(ListFrameSource(frames), overlap=True).frames == 3
    assert calls.count("flint-post") == 3  # the heads' thread asks for itself
    assert len(calls) == 6


def test_a_torch_cap_limits_torch_threads_but_not_the_cores_reported() -> None:
    before = torch.get_num_threads()
    try:
        clock = _Clock([0.0, 0.0, 1.0])
        governor = ThreadGovernor(2, interval_s=0.0, sampler=clock)
        governor.torch_cap = 1
        assert governor() == 2 and torch.get_num_threads() == 1  # both cores free, torch 1
        assert governor() == 1 and torch.get_num_threads() == 1  # a competitor took one
        assert "torch 1 beside" in governor.describe()
    finally:
        torch.set_num_threads(before)


def test_the_pipeline_caps_torch_at_one_thread_beside_a_backbone_with_its_own_pool() -> None:
    from flint.core.ipm import GridSpec
    from flint.core.pipeline import Pipeline
    from flint.testing import FakeBackbone, ListFrameSource, make_frame, random_head

    class OwnPool(FakeBackbone):
        @property
        def own_threads(self) -> bool:
            return True

    before = torch.get_num_threads()
    grid = GridSpec(x_max=4.0, y_min=-2.0, y_max=2.0)
    try:
        for backbone, cap in ((FakeBackbone(), 0), (OwnPool(), 1)):
            governor = ThreadGovernor(2, interval_s=60.0, sampler=lambda: None)
            pipe = Pipeline(backbone, {"h": random_head(backbone)}, grid, threads=governor)
            assert governor.torch_cap == cap
            assert pipe.run(ListFrameSource([make_frame(0)])).frames == 1
            assert torch.get_num_threads() == (cap or 2)
    finally:
        torch.set_num_threads(before)


def test_openvino_backbones_say_they_run_on_their_own_threads() -> None:
    from flint.bench.peers import PEERS
    from flint.plugins.backbones.runtime import RUNTIMES

    own = {name for name, r in {**RUNTIMES, **PEERS}.items() if r.own_threads}
    assert own == {
        "onnxruntime",
        "onnxruntime_int8",
        "openvino",
        "openvino_bf16",
        "openvino_int8",
        "optimum_openvino",
    }


def test_threads_calling_the_governor_at_once_sample_one_at_a_time() -> None:
    """The pipeline's threads ask at the same moments; samples taken microseconds apart once
    read as dozens of busy cores and dropped the count to one with nothing else running."""
    import threading
    import time

    inside = 0
    most = 0
    lock = threading.Lock()

    def sampler() -> CpuSample:  # an idle machine, read slowly
        nonlocal inside, most
        with lock:
            inside += 1
            most = max(most, inside)
        time.sleep(0.01)  # the other threads arrive meanwhile
        with lock:
            inside -= 1
        return CpuSample(busy_s=0.0, own_s=0.0, wall_s=time.monotonic())

    governor = ThreadGovernor(2, interval_s=0.0, sampler=sampler)
    start = threading.Barrier(4)

    def ask() -> None:
        start.wait()
        for _ in range(20):
            governor()

    before = torch.get_num_threads()
    try:
        workers = [threading.Thread(target=ask) for _ in range(4)]
        for w in workers:
            w.start()
        for w in workers:
            w.join()
    finally:
        torch.set_num_threads(before)
    assert most == 1
    assert governor.threads == 2 and governor.changes == 0  # nobody else is busy


def test_a_fixed_count_holds_on_the_heads_thread_beside_the_prefetch_thread() -> None:
    """The prefetch thread runs torch on one thread; the heads' thread, started after it, must
    keep the pipeline's fixed count instead of taking the last count set in the process."""
    from flint.core.interfaces import CostmapSink
    from flint.core.ipm import GridSpec
    from flint.core.pipeline import Pipeline
    from flint.testing import FakeBackbone, ListFrameSource, make_frame, random_head

    seen: list[int] = []

    class Counting(CostmapSink):
        name = "counting"

        def write(self, estimate: object) -> None:
            seen.append(torch.get_num_threads())  # on the heads' thread with the overlap

    backbone = FakeBackbone()
    grid = GridSpec(x_max=4.0, y_min=-2.0, y_max=2.0)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        pipe = Pipeline(backbone, {"h": random_head(backbone)}, grid, [Counting()])
        frames = [make_frame(i, seed=i) for i in range(4)]
        assert pipe.run(ListFrameSource(frames), prefetch=2, overlap=True).frames == 4
    finally:
        torch.set_num_threads(before)
    assert seen == [2, 2, 2, 2]
