"""The per-frame path: source → backbone (once) → every head → IPM → sinks, timed per stage."""

from __future__ import annotations

import logging
import signal
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import torch

from flint.core.errors import (
    CheckpointError,
    ConfigError,
    FlintError,
    FrameError,
    OutputError,
    require_options,
)
from flint.core.heads import HeadBank
from flint.core.interfaces import (
    Backbone,
    CostmapSink,
    FrameSource,
    Head,
    LabelSample,
    LabelStrategy,
)
from flint.core.interrupts import held_interrupts, signal_of
from flint.core.ipm import GridSpec, GroundProjector
from flint.core.overlap import FrameReader, PostWorker, Prefetcher
from flint.core.threads import ThreadGovernor
from flint.core.timing import StageTimer, format_table, process_age_s
from flint.core.types import Estimate, FeatureGrid, Frame, PatchLabels

log = logging.getLogger(__name__)


def check_heads(backbone: Backbone, heads: Mapping[str, Head]) -> None:
    """Every head must have been trained on this backbone's features."""
    for name, head in heads.items():
        if head.backbone_id == backbone.backbone_id and head.feature_dim != backbone.feature_dim:
            raise CheckpointError(
                f"head '{name}' takes {head.feature_dim}-d features of {head.backbone_id}, but "
                f"this {backbone.backbone_id} makes {backbone.feature_dim}-d ones (the head was "
                "trained with another version of the backbone): retrain the head on "
                f"{backbone.backbone_id}"
            )
        if head.backbone_id != backbone.backbone_id:
            raise CheckpointError(
                f"head '{name}' was trained on backbone {head.backbone_id} ({head.feature_dim}-d "
                f"features), not {backbone.backbone_id} ({backbone.feature_dim}-d): "
                f"pass backbone={head.backbone_id} or retrain the head on {backbone.backbone_id}"
            )


@runtime_checkable
class CountsPublished(Protocol):
    """A sink that counts what it published by kind (a live sink: costmap, unknown, overlay)."""

    published: Counter[str]


@dataclass
class RunSummary:
    """What a run did: frame counts, skips by reason, and per-stage latency.

    ``frames`` counts the frames every sink was handed: an interrupted run counts exactly what
    it wrote.
    """

    frames: int = 0
    skipped: Counter[str] = field(default_factory=Counter)
    dropped: int = 0
    wall_s: float = 0.0
    """The whole run, opening and closing the sinks included."""
    frames_s: float = 0.0
    """The frame loop alone: from asking for the first frame to the last sink write."""
    stages_ms: dict[str, dict[str, float]] = field(default_factory=dict)
    interrupted: bool = False
    signal: str = ""
    """The signal that interrupted the run (SIGINT, SIGTERM), when one did."""
    error: str = ""
    """Why the run stopped early when an output failed (a full disk)."""
    head_precision: str = "fp32"
    """The precision the fused heads ran at (``auto`` resolved)."""
    published: dict[str, dict[str, int]] = field(default_factory=dict)
    """What each counting sink published, by kind (``unknown``: all-unknown grids)."""
    backbone_runtime: str = ""
    """What the backbone ran on (``auto`` resolved; whether the compiled model was cached)."""
    threads: str = ""
    """torch's intra-op threads: a fixed count, or how the automatic count ended up."""
    overlap: str = ""
    """Whether the stages around the backbone ran on other threads, and why (``flint run``)."""
    first_frame_s: float | None = None
    """Seconds from the process's launch (imports, config, loading the backbone included) to
    the first frame handed to every sink; None where the kernel does not say."""

    @property
    def fps(self) -> float:
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0

    def as_dict(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "skipped": dict(self.skipped),
            "dropped": self.dropped,
            "wall_s": self.wall_s,
            "frames_s": self.frames_s,
            "fps": self.fps,
            "stages_ms": self.stages_ms,
            "interrupted": self.interrupted,
            "signal": self.signal,
            "error": self.error,
            "head_precision": self.head_precision,
            "published": self.published,
            "backbone_runtime": self.backbone_runtime,
            "threads": self.threads,
            "overlap": self.overlap,
            "first_frame_s": self.first_frame_s,
        }

    def table(self) -> str:
        rows = [
            [s, f"{v['mean']:.2f}", f"{v['median']:.2f}", f"{v['p95']:.2f}", str(int(v["count"]))]
            for s, v in self.stages_ms.items()
        ]
        head = f"{self.frames} frames in {self.wall_s:.2f} s ({self.fps:.1f} frames/s)"
        skips = ", ".join(f"{k}: {v}" for k, v in self.skipped.items()) or "none"
        text = format_table(rows, ["stage", "mean ms", "median ms", "p95 ms", "n"])
        heads = f"heads at {self.head_precision}"
        lines = [f"{head}; skipped: {skips}; dropped: {self.dropped}; {heads}"]
        if self.backbone_runtime or self.threads:
            lines.append(f"backbone on {self.backbone_runtime or '?'}; threads {self.threads}")
        if self.overlap:
            lines.append(self.overlap)
        if self.first_frame_s is not None:
            lines.append(f"first frame {self.first_frame_s:.2f} s after launch")
        for sink, counts in self.published.items():
            kinds = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
            lines.append(f"sink {sink} published: {kinds or 'nothing'}")
        if self.interrupted:
            lines.append(f"interrupted by {self.signal or 'SIGINT'} after {self.frames} frames")
        return "\n".join([*lines, text])


def check_run_counts(*, batch_size: int, max_frames: int, prefetch: int) -> None:
    """ConfigError unless ``batch_size`` >= 1, ``max_frames`` >= 0 (0: all) and ``prefetch``
    >= -1 (-1: auto, as ``flint run`` resolves it)."""
    require_options(
        "flint run",
        (batch_size >= 1, f"batch_size must be 1 or more (got batch_size={batch_size})"),
        (max_frames >= 0, f"max_frames must be 0 (all) or more (got max_frames={max_frames})"),
        (prefetch >= -1, f"prefetch must be -1 (auto), 0 (off) or more (got prefetch={prefetch})"),
    )


class Pipeline:
    """Runs one backbone and any number of heads per frame and hands estimates to the sinks."""

    def __init__(
        self,
        backbone: Backbone,
        heads: Mapping[str, Head],
        grid: GridSpec,
        sinks: Sequence[CostmapSink] = (),
        strategies: Mapping[str, LabelStrategy] | None = None,
        *,
        head_precision: str = "fp32",
        threads: Callable[[], int] | None = None,
    ) -> None:
        """``threads``, when given, is called on each thread before its torch work of a batch
        (a :class:`~flint.core.threads.ThreadGovernor`: the thread count for the load now).
        Beside a backbone with a thread pool of its own (``own_threads``: OpenVINO) the
        governor's torch threads are capped at one: torch then only preprocesses and runs the
        heads, and two of its OpenMP threads, spinning between those small jobs, took 3-4 ms a
        frame from OpenVINO's pool (docs/speed.md, eighth pass)."""
        if not heads and not strategies:
            raise ConfigError("the pipeline needs at least one head (flint run +head=<name>)")
        check_heads(backbone, heads)
        for name, strategy in (strategies or {}).items():
            if strategy.needs_trajectory:
                raise ConfigError(
                    f"label strategy '{name}' needs the future trajectory, which a streaming run "
                    "does not have; its labels need an offline pass over a log: "
                    f"flint label strategy={name} data=<logs>"
                )
        self.backbone = backbone
        self.bank = HeadBank(heads, precision=head_precision)
        self.grid = grid
        self.sinks = list(sinks)
        self.strategies = dict(strategies or {})
        self.timer = StageTimer()
        self.threads = threads
        if isinstance(threads, ThreadGovernor) and backbone.own_threads:
            threads.torch_cap = 1
        self._projector: GroundProjector | None = None
        self._threads_now = 2
        """The thread count the governor gave the last backbone pass (2: none given)."""

    def projector(self, frame: Frame) -> GroundProjector:
        """The ground projector for this frame's camera, rebuilt only when the geometry changes."""
        grid_shape = self.backbone.grid_shape
        p = self._projector
        if p is None or not p.matches(frame.camera, frame.T_base_camera, grid_shape):
            p = self._projector = GroundProjector(
                self.grid, frame.camera, frame.T_base_camera, grid_shape
            )
        return p

    def process(self, frames: Sequence[Frame], batch: torch.Tensor | None = None) -> list[Estimate]:
        """Estimates for a batch of frames (one backbone pass for the batch; ``batch``: their
        backbone input if it was made ahead)."""
        return self.estimate(frames, self.encode(frames, batch))

    def encode(self, frames: Sequence[Frame], batch: torch.Tensor | None = None) -> FeatureGrid:
        """Preprocess a batch of frames (unless ``batch``, their input made ahead, is given)
        and run the backbone once on it."""
        if self.threads is not None:
            self._threads_now = self.threads()
        if batch is None:
            with self.timer("preprocess"):
                batch = self.backbone.preprocess([f.image for f in frames])
        with self.timer("backbone"):
            return self.backbone.encode(batch)

    def estimate(self, frames: Sequence[Frame], grid: FeatureGrid) -> list[Estimate]:
        """Every head, the IPM and the label previews of an encoded batch."""
        if self.threads is not None:
            self.threads()  # the overlap thread has a thread count of its own
        t = self.timer
        with t("heads"):
            probs = {n: p.numpy() for n, p in self.bank.probabilities(grid.features).items()}
        estimates = []
        for i, frame in enumerate(frames):
            with t("ipm"):
                proj = self.projector(frame)
                per_frame = {n: p[i] for n, p in probs.items()}
                costmaps = {
                    n: proj.project(p, frame.stamp_ns, frame.T_odom_base)
                    for n, p in per_frame.items()
                }
            labels: dict[str, PatchLabels] = {}
            if self.strategies:
                with t("labels"):
                    labels = self._labels(frame, grid.features[i : i + 1], grid.backbone_id)
            estimates.append(Estimate(frame, per_frame, costmaps, labels))
        return estimates

    def _labels(
        self, frame: Frame, features: torch.Tensor, backbone_id: str
    ) -> dict[str, PatchLabels]:
        sample = LabelSample(frame, self.backbone.grid_shape, FeatureGrid(features, backbone_id))
        return {n: s.label(sample) for n, s in self.strategies.items()}

    def emit(self, estimates: Iterable[Estimate]) -> None:
        for est in estimates:
            for sink in self.sinks:
                with self.timer(f"sink:{sink.name}"):
                    sink.write(est)

    def run(
        self,
        source: FrameSource,
        *,
        batch_size: int = 1,
        max_frames: int = 0,
        progress: bool = False,
        prefetch: int = 0,
        overlap: bool = False,
    ) -> RunSummary:
        """Process every frame of ``source``; bad frames are skipped and counted, not fatal.

        ``prefetch`` > 0 reads (decodes) up to that many frames ahead on a background thread
        and makes their backbone input there; its time is then ``source`` and ``preprocess``
        (on that thread) and ``source_wait`` (what the pipeline still waited). Live sources are never read ahead: they deliver the newest frame when
        asked. ``overlap`` runs the heads, IPM and sinks of a batch on a second thread while
        the backbone encodes the next batch (estimates still reach the sinks in order).
        """
        check_run_counts(batch_size=batch_size, max_frames=max_frames, prefetch=prefetch)
        summary = RunSummary(head_precision=self.bank.precision)
        t0 = time.perf_counter()
        opened: list[CostmapSink] = []
        reader: FrameReader | None = None
        post: PostWorker | None = None
        loop_t0 = time.perf_counter()
        try:
            for sink in self.sinks:
                sink.open()
                opened.append(sink)
            reader = (
                Prefetcher(source, self.timer, prefetch, self._prepare)
                if prefetch > 0 and not source.live
                else FrameReader(source, self.timer)
            )
            total = _expected(source, max_frames) if progress else 0
            batches = self._batches(reader, source.live, batch_size, max_frames, progress, total)
            # without a governor the heads' thread keeps this thread's fixed count
            fixed = torch.get_num_threads() if self.threads is None else 0
            post = PostWorker(lambda f, g: self._finish(f, g, summary), fixed) if overlap else None
            loop_t0 = time.perf_counter()
            if post is None:
                self._run_sequential(batches, reader, summary)
            else:
                self._run_overlapped(batches, reader, summary, post)
        except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: close the outputs, keep the summary
            _interrupted(summary, signal_of(exc))
        except OutputError as exc:  # a full disk: stop, keep what was written and the summary
            log.error("stopping after %d frames: %s", summary.frames, exc)
            summary.error = str(exc)
        finally:
            summary.frames_s = time.perf_counter() - loop_t0
            with held_interrupts() as held:  # a second Ctrl-C must not cut the closing short
                self._close(summary, post, reader, opened, source)
            if held.signum is not None and not summary.interrupted:
                _interrupted(summary, held.signum)
        summary.wall_s = time.perf_counter() - t0
        summary.skipped.update(source.stats.skipped)
        summary.dropped = source.stats.dropped
        summary.stages_ms = self.timer.summary_ms()
        return summary

    def _close(
        self,
        summary: RunSummary,
        post: PostWorker | None,
        reader: FrameReader | None,
        sinks: Sequence[CostmapSink],
        source: FrameSource,
    ) -> None:
        """Close everything that was opened, sinks in the reverse order of opening (a sink
        opened first, such as a recorder, closes last), every one even when one fails."""
        if post is not None:
            post.close()
        if reader is not None:
            reader.close()
        for sink in reversed(sinks):
            try:
                sink.close()
            except OutputError as exc:
                log.error("%s", exc)
                summary.error = summary.error or str(exc)
            if isinstance(sink, CountsPublished):
                summary.published[sink.name] = dict(sink.published)
        source.close()

    def _prepare(self, frame: Frame) -> torch.Tensor:
        """One frame's backbone input, on the prefetch thread."""
        return self.backbone.preprocess([frame.image])

    def _run_sequential(
        self, batches: Iterator[list[Frame]], reader: FrameReader, summary: RunSummary
    ) -> None:
        for batch in batches:
            try:
                estimates = self.process(batch, reader.prepared(batch))
            except FrameError as exc:
                _skip(summary, batch, exc)
                continue
            with held_interrupts() as held:  # every sink gets the frame and it is counted
                self.emit(estimates)
                _count(summary, batch)
            held.reraise()

    def _run_overlapped(
        self,
        batches: Iterator[list[Frame]],
        reader: FrameReader,
        summary: RunSummary,
        post: PostWorker,
    ) -> None:
        for batch in batches:
            try:
                grid = self.encode(batch, reader.prepared(batch))
            except FrameError as exc:
                _skip(summary, batch, exc)
                continue
            post.submit(batch, grid)
            if self._threads_now < 2:
                # no core to spare now (another process holds one): the next backbone pass
                # waits for this batch's heads and sinks rather than fight them for the core
                post.wait_idle()
        post.finish()

    def _finish(self, batch: Sequence[Frame], grid: FeatureGrid, summary: RunSummary) -> None:
        """The post-backbone half of a batch (on the overlap thread)."""
        try:
            estimates = self.estimate(batch, grid)
        except FrameError as exc:
            _skip(summary, batch, exc)
            return
        self.emit(estimates)
        with _SUMMARY_LOCK:
            _count(summary, batch)

    def _batches(
        self,
        reader: FrameReader,
        live: bool,
        batch_size: int,
        max_frames: int,
        progress: bool,
        total: int = 0,
    ) -> Iterator[list[Frame]]:
        bar = _progress(progress, total or max_frames)
        batch: list[Frame] = []
        count = 0
        while not max_frames or count < max_frames:
            frame = reader.next()
            if frame is None:
                break
            batch.append(frame)
            count += 1
            bar.update(1)
            if len(batch) == batch_size or live:
                yield batch
                batch = []
        if batch:
            yield batch
        bar.close()


_SUMMARY_LOCK = threading.Lock()


def _interrupted(summary: RunSummary, signum: int) -> None:
    summary.interrupted = True
    summary.signal = signal.Signals(signum).name
    log.warning("interrupted by %s after %d frames", summary.signal, summary.frames)


def _count(summary: RunSummary, batch: Sequence[Frame]) -> None:
    """Count a batch every sink has been handed (the first one also stamps the start-up)."""
    if not summary.frames:
        summary.first_frame_s = process_age_s()
    summary.frames += len(batch)


def _skip(summary: RunSummary, batch: Sequence[Frame], exc: FrameError) -> None:
    log.warning("skipping %d frame(s): %s", len(batch), exc)
    with _SUMMARY_LOCK:
        summary.skipped[type(exc).__name__] += len(batch)


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _expected(source: FrameSource, max_frames: int) -> int:
    """The bar's total: what the source says it holds, capped by max_frames (0: unknown)."""
    try:
        n = source.expected_frames()
    except FlintError:
        n = None
    if n is None:
        return max_frames
    return min(n, max_frames) if max_frames else n


def _progress(enabled: bool, total: int) -> Any:
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total or None, unit="frame", desc="flint run", dynamic_ncols=True)
