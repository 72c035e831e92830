"""``flint label``: self-supervised (and ground-truth) labels for a dataset of logs.

Three phases, each resumable: every run's backbone features into a cache shared by all
strategies; the dataset-level fit of strategies that need one (on the training split); then
each run's labels for every strategy, one shard per strategy and run. Finished work is found by
fingerprint and never redone; a run that fails on bad input is reported and the others finish.

The per-run work of the first and last phase is one task per run, run by the configured
executor (``executor=local``: here, in order; ``executor=ray``: on a cluster, each worker
reading the logs and writing the shards by path); the fit stays here, it is dataset-level.
"""

from __future__ import annotations

import logging
import time
from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from flint.assemble import apply_process_options, build_group, build_plugin, top_level_options
from flint.config import config_groups
from flint.core.command import Command
from flint.core.errors import ConfigError, FlintError, require_options
from flint.core.hookspecs import Register, hookimpl
from flint.core.interfaces import Backbone, FrameSource, LabelStrategy
from flint.core.registry import SELECTOR_KEY, Registry
from flint.core.robot import RobotGeometry
from flint.executor import Executor, Outcome, Task, Work, build_executor
from flint.executor.base import OnOutcome
from flint.executor.timeline import mark
from flint.io.bag_reader import open_bag
from flint.io.outputs import check_writable
from flint.label.cache import FeatureCache, HoodOptions
from flint.label.job import (
    Chunk,
    DropRules,
    chunk_done,
    chunks_of,
    join_chunks,
    label_run,
    shard_done,
    shard_path,
)
from flint.label.quality import LabelTally
from flint.label.runs import Run, find_runs, split_runs
from flint.label.store import (
    FORMAT,
    fingerprint,
    read_json,
    read_metadata,
    read_tensors,
    write_atomic,
    write_json_atomic,
)

log = logging.getLogger(__name__)


CHUNK_MARK = "#"
"""Between a run's name and its chunk in a task's key (``forest_1#2/5``)."""


def _default_ground_truth() -> dict[str, str]:
    return {
        "traversable": "/gt/traversable",
        "semantic": "/gt/semantic",
        "instance": "/gt/instance",
    }


@dataclass
class LabelOptions:
    """The top-level options of ``flint label`` (source, backbone, strategy and segmenter are
    configured in their own nodes)."""

    data: Any = None
    """The logs: a folder of logs (rosbag2 folders, .mcap, .bag) or a list of log paths."""
    out: str = "labels"
    """Output folder: labels/<strategy>/<run>.safetensors, summary.json, split.json, figures."""
    cache: str = ""
    """Feature cache folder ("" = <out>/features/<backbone id>-<H>x<W>); one backbone per folder."""
    val_fraction: float = 0.15
    """Share of the runs held out for validation (split by run, never by frame)."""
    seed: int = 0
    """Seed of the split and of every strategy's fit."""
    fit_frames: int = 500
    """Frames (spread over the training runs) a fitting strategy (stego) learns from."""
    batch_size: int = 8
    """Frames per backbone pass while extracting features."""
    drop: DropRules = field(default_factory=DropRules)
    """When frames are dropped as stationary."""
    hood: HoodOptions = field(default_factory=HoodOptions)
    """The per-run vehicle-hood mask, excluded from every label."""
    robot: RobotGeometry = field(default_factory=RobotGeometry)
    """Wheel geometry of the robot that drove, used when a log records none (flint-sim logs
    record theirs)."""
    ground_truth: dict[str, str] = field(default_factory=_default_ground_truth)
    """Ground-truth images read where a log has them (name -> topic): 'traversable' scores the
    labels (precision, coverage), 'semantic' / 'instance' feed the oracle segmenter."""
    figure: int = -1
    """Draw the label figure for this frame index of figure_run (-1: none)."""
    figure_run: str = ""
    """The run of the figure ("" = the first run)."""
    chunk_frames: int = 0
    """Label a run in tasks of this many frames each (0: one task per run), so a heavy
    segmenter's (sam3's) work on one long log spreads over a cluster's workers; the shards
    are the same either way (joined in frame order once every chunk is done)."""
    threads: int = 0
    """torch intra-op threads (0 = torch's default)."""
    progress: bool = True
    """Show progress bars."""
    log_level: str = "INFO"
    """Python logging level."""


class LabelCommand(Command):
    """Label a dataset of logs with one or more strategies."""

    name = "label"
    help = "make training labels from driving (traj, sam3, stego, hltm …) for a dataset of logs"
    config_name = "label"
    options = LabelOptions

    def run(self, cfg: Any) -> int:
        mark("driver: command starts")
        opts: LabelOptions = top_level_options(LabelOptions, cfg)
        require_options(
            "flint label",
            (
                opts.chunk_frames >= 0,
                f"chunk_frames must be 0 (off) or more, got {opts.chunk_frames}",
            ),
            (opts.figure >= -1, f"figure must be a frame index or -1 (none), got {opts.figure}"),
        )
        check_writable(opts.out, "out")  # before any log is read
        if opts.cache:
            check_writable(opts.cache, "cache")
        apply_process_options(opts.log_level, opts.threads)
        if opts.data is None:
            raise ConfigError("flint label needs data=<folder of logs> (or data=[a.mcap,b.mcap])")
        strategies = build_strategies(self.registry, cfg)
        mark("driver: strategies built")
        data = opts.data if isinstance(opts.data, str) else list(opts.data)
        runs = find_runs(data)
        out = Path(opts.out).expanduser()
        split = split_runs([r.name for r in runs], opts.val_fraction, opts.seed)
        executor = build_executor(cfg.get("executor"), progress=opts.progress)
        write_json_atomic(out / "split.json", {**split, "seed": opts.seed})
        work = _RunWork.of(cfg, out, frame_progress=opts.progress and executor.in_process)
        with executor:
            # a cluster's workers start and build their backbone and strategies meanwhile
            executor.prepare(work, tasks=len(runs))
            mark("driver: executor ready")
            backbone = build_plugin(self.registry, "backbone", cfg.backbone)
            mark("driver: backbone built")
            cache = FeatureCache(_cache_dir(opts, out, backbone), backbone)
            live = _Live(self.registry, cfg, opts, backbone, cache, strategies)
            job = _Job(live, out, executor, work)
            job.features(runs, train=split["train"])  # and the fit, once the training runs' are in
            job.label(runs)
        mark("driver: executor closed")
        summary = job.summary(runs, split)
        write_json_atomic(out / "summary.json", summary)
        _print_summary(summary)
        if opts.figure >= 0:
            from flint.label.figure import write_label_figure

            run = next((r for r in runs if r.name == opts.figure_run), runs[0])
            path = write_label_figure(job, run, opts.figure, out / "figures")
            print(f"label figure: {path}")
        print(f"summary: {out / 'summary.json'}")
        mark("driver: done")
        return 1 if job.failed else 0


def build_strategies(registry: Registry, cfg: Any) -> dict[str, LabelStrategy]:
    """Every configured strategy, with the segmenter it asks for bound."""
    strategies: dict[str, LabelStrategy] = build_group(registry, "strategy", cfg)
    if not strategies:
        names = sorted(n for n, _ in config_groups(registry).get("strategy", []))
        raise ConfigError(
            f"no label strategy: pass strategy=<name> or strategy=[a,b] (options: {', '.join(names)})"
        )
    for strategy in strategies.values():
        name = strategy.segmenter_name
        if name:
            node = cfg.get("segmenter")
            if not node or node.get(SELECTOR_KEY) != name:
                node = OmegaConf.create({SELECTOR_KEY: name})
            strategy.bind_segmenter(registry.create("segmenter", name, node))
    return strategies


def _cache_dir(opts: LabelOptions, out: Path, backbone: Backbone) -> Path:
    if opts.cache:
        return Path(opts.cache).expanduser()
    h, w = backbone.input_size
    return out / "features" / f"{backbone.backbone_id}-{h}x{w}"


class _Live:
    """The live objects the per-run tasks work with: built by the command here, and once per
    worker process from :class:`_RunWork` elsewhere."""

    def __init__(
        self,
        registry: Registry,
        cfg: Any,
        opts: LabelOptions,
        backbone: Backbone,
        cache: FeatureCache,
        strategies: dict[str, LabelStrategy],
    ) -> None:
        self.registry, self.cfg, self.opts = registry, cfg, opts
        self.backbone, self.cache, self.strategies = backbone, cache, strategies
        self.fitted: dict[str, str] = {}
        """Fitting strategy -> the fingerprint of the state it holds."""

    def load_fitted(self, wanted: dict[str, str], out: Path) -> None:
        """Give each fitting strategy the state ``wanted`` names, from its file under ``out``
        (once per process; the fit itself runs on the driver)."""
        for name, fp in wanted.items():
            if self.fitted.get(name) == fp:
                continue
            path = out / "labels" / name / "state.safetensors"
            meta = read_metadata(path)
            if meta is None or meta.get("fingerprint") != fp:
                raise ConfigError(f"{path}: not the state {name} was fitted to on the driver")
            self.strategies[name].load_state(read_tensors(path)[0])
            self.fitted[name] = fp

    def source(self, run: Run, ground_truth: bool) -> FrameSource:
        """The configured source on one run's log (with the ground truth it has, if asked)."""
        node = OmegaConf.merge(self.cfg.source, {"path": str(run.path)})
        assert isinstance(node, DictConfig)
        if ground_truth and "ground_truth_topics" in node:
            with open_bag(run.path) as bag:
                have = bag.topics
            wanted = {k: v for k, v in self.opts.ground_truth.items() if v in have}
            node.ground_truth_topics = {**wanted, **node.ground_truth_topics}
        return build_plugin(self.registry, "source", node)

    def robot(self, source: FrameSource) -> RobotGeometry:
        return source.robot_geometry or self.opts.robot


@dataclass
class _RunWork(Work):
    """What the per-run tasks of a job share, as plain data a cluster can ship: the composed
    config (resolved), the cache and output folders. Both phases' tasks run on the same live
    objects, so a worker builds them once per job."""

    cfg: dict[str, Any]
    out: str
    frame_progress: bool
    """Per-run frame bars (only where the tasks run in the command's process)."""

    @classmethod
    def of(cls, cfg: Any, out: Path, *, frame_progress: bool) -> _RunWork:
        """The job's work from its composed config (known before the driver builds anything,
        so a cluster can start building it)."""
        plain = OmegaConf.to_container(cfg, resolve=True)
        assert isinstance(plain, dict)
        plain.pop("executor", None)  # where tasks run changes nothing they make
        return cls({str(k): v for k, v in plain.items()}, str(out), frame_progress)

    def setup(self) -> _Live:
        registry = Registry.load()
        mark("setup: registry loaded")
        cfg = OmegaConf.create(self.cfg)
        opts: LabelOptions = top_level_options(LabelOptions, cfg)
        backbone = build_plugin(registry, "backbone", cfg.backbone)
        mark("setup: backbone built")
        cache = FeatureCache(_cache_dir(opts, Path(self.out), backbone), backbone)
        strategies = build_strategies(registry, cfg)
        mark("setup: strategies built")
        return _Live(registry, cfg, opts, backbone, cache, strategies)

    def run(self, live: _Live, task: _FeatureTask | _LabelTask) -> Any:
        return task(live, self)


@dataclass(frozen=True)
class _FeatureTask:
    """One run's backbone features into the cache; returns its frame count."""

    run: Run
    fingerprint: str
    """Of the run's log (what the cache entry is checked against)."""

    def __call__(self, live: _Live, work: _RunWork) -> int:
        return live.cache.extract(
            self.run,
            live.source(self.run, ground_truth=False),
            live.backbone,
            self.fingerprint,
            batch_size=live.opts.batch_size,
            progress=work.frame_progress,
            hood=live.opts.hood,
        )


@dataclass(frozen=True)
class _LabelTask:
    """One run's shards of the strategies still to do; returns each one's labelling seconds."""

    run: Run
    fingerprints: dict[str, str]
    """Every strategy's shard fingerprint for this run."""
    todo: list[str]
    """The strategies whose shard is not done."""
    fitted: dict[str, str]
    """Fitting strategy -> the fingerprint of the state it labels with (read from its file)."""
    chunk: Chunk | None = None
    """Only this chunk of the run (its chunk shards; the driver joins them)."""

    def __call__(self, live: _Live, work: _RunWork) -> dict[str, float]:
        live.load_fitted(self.fitted, Path(work.out))
        source = live.source(self.run, ground_truth=True)
        done = label_run(
            self.run,
            source,
            {n: live.strategies[n] for n in self.todo},
            live.cache,
            Path(work.out),
            self.fingerprints,
            robot=live.robot(source),
            drop=live.opts.drop,
            progress=work.frame_progress,
            chunk=self.chunk,
        )
        return {name: res.seconds for name, res in done.items()}


class _Job:
    """The state of one ``flint label`` invocation across its phases."""

    def __init__(self, live: _Live, out: Path, executor: Executor, work: _RunWork) -> None:
        self.live, self.out, self.executor, self.work = live, out, executor, work
        self.opts = live.opts
        self.failed: dict[str, str] = {}
        self.ok: list[Run] = []
        self.seconds: defaultdict[str, float] = defaultdict(float)
        self.run_fp: dict[str, str] = {}
        self.state_fp: dict[str, str] = {}

    @property
    def cache(self) -> FeatureCache:
        return self.live.cache

    @property
    def strategies(self) -> dict[str, LabelStrategy]:
        return self.live.strategies

    def source(self, run: Run, ground_truth: bool) -> FrameSource:
        return self.live.source(run, ground_truth)

    def robot(self, source: FrameSource) -> RobotGeometry:
        return self.live.robot(source)

    def _run(
        self, tasks: list[Task], desc: str, on_outcome: OnOutcome | None = None
    ) -> dict[str, Outcome]:
        outcomes = self.executor.map(
            self.work, tasks, desc=desc, state=self.live, on_outcome=on_outcome
        )
        for task in tasks:  # in task order, whatever order they finished in
            error = outcomes[task.key].error
            if error is not None:
                run, _, chunk = task.key.partition(CHUNK_MARK)
                if chunk:
                    log.error("run %s, chunk %s failed", run, chunk)
                if run not in self.failed:  # a run fails with its first failing chunk
                    self._fail_message(run, error)
        return outcomes

    # --- phase 1: features -----------------------------------------------------------------

    def features(self, runs: list[Run], train: list[str]) -> None:
        """Every run's features, then the dataset-level fit of the strategies that need one,
        started as soon as the training runs' features are in: their tasks go first, and on a
        cluster the validation runs' features are extracted while the driver fits."""
        t0 = time.perf_counter()
        tasks: list[Task] = []
        for run in runs:
            try:
                self.run_fp[run.name] = fp = run.fingerprint()
            except OSError as exc:
                self._fail(run, exc)
                continue
            if not self.cache.has(run, fp):
                tasks.append(Task(run.name, _FeatureTask(run, fp)))
        tasks.sort(key=lambda t: t.key not in train)  # stable: the training runs first
        waiting = {t.key for t in tasks if t.key in train}
        lost: set[str] = set()
        fit = _Once()

        def fit_when_ready(outcome: Outcome) -> None:
            waiting.discard(outcome.key)
            if not outcome.ok:
                lost.add(outcome.key)
            if not waiting:
                fit(lambda: self._fit_train(runs, train, lost))

        self._run(tasks, "features", on_outcome=fit_when_ready)
        self.ok = [r for r in runs if r.name in self.run_fp and r.name not in self.failed]
        fit(lambda: self._fit_train(runs, train, lost))  # where no task was waited for
        self.seconds["features"] += time.perf_counter() - t0 - fit.seconds
        fit.raise_error()

    def _fit_train(self, runs: list[Run], train: list[str], lost: set[str]) -> None:
        usable = [
            r
            for r in runs
            if r.name in train
            and r.name in self.run_fp
            and r.name not in self.failed
            and r.name not in lost
        ]
        self.fit(self.strategies, usable)

    def fit(self, strategies: dict[str, LabelStrategy], train: list[Run]) -> None:
        for name, strategy in strategies.items():
            base = [name, type(strategy).__qualname__, _config_json(strategy), self.cache.key]
            if not strategy.fits:
                self.state_fp[name] = fingerprint(*base)
                continue
            fp = fingerprint(
                *base, [self.run_fp[r.name] for r in train], self.opts.fit_frames, self.opts.seed
            )
            path = self.out / "labels" / name / "state.safetensors"
            meta = read_metadata(path)
            t0 = time.perf_counter()
            if meta is not None and meta.get("fingerprint") == fp:
                strategy.load_state(read_tensors(path)[0])
            else:
                if not train:
                    raise ConfigError(
                        f"strategy {name} fits on the training runs, and none is usable"
                    )
                torch.manual_seed(self.opts.seed)
                strategy.fit(self._fit_sample(train))
                write_atomic(path, strategy.state(), {"fingerprint": fp, "strategy": name})
            self.live.fitted[name] = fp  # tasks run here label with it as it is
            self.seconds[f"fit:{name}"] += time.perf_counter() - t0
            self.state_fp[name] = fp
            mark(f"driver: fit of {name} done")

    def _fit_sample(self, train: list[Run]) -> torch.Tensor:
        """Up to fit_frames feature grids, spread evenly over the training runs (float32)."""
        counts = {r.name: len(self.cache.load(r).stamps_ns) for r in train}
        total = sum(counts.values())
        want = min(self.opts.fit_frames, total)
        picks = set(np.linspace(0, total - 1, want).round().astype(int).tolist())
        grids, offset = [], 0
        for run in train:
            n = counts[run.name]
            rows = [i - offset for i in range(offset, offset + n) if i in picks]
            if rows:
                grids.append(self.cache.load(run).features[rows].float())
            offset += n
        return torch.cat(grids)

    # --- phase 3: labels -------------------------------------------------------------------

    def fingerprints(self, run: Run, robot: RobotGeometry) -> dict[str, str]:
        """What each strategy's shard of ``run`` depends on, as one hash per strategy."""
        common = [FORMAT, self.run_fp[run.name], asdict(self.opts.drop), self.cache.key]
        common.append(robot.as_dict())
        return {name: fingerprint(*common, self.state_fp[name]) for name in self.strategies}

    def label(self, runs: list[Run]) -> None:
        tasks: list[Task] = []
        joins: list[tuple[Run, dict[str, str], list[str], list[Chunk]]] = []
        for run in [r for r in runs if r in self.ok]:
            try:
                fps = self.fingerprints(run, self.robot(self.source(run, ground_truth=True)))
            except (FlintError, OSError) as exc:
                self._fail(run, exc)
                continue
            todo = [n for n in self.strategies if not shard_done(self.out, n, run, fps[n])]
            fitted = {n: self.state_fp[n] for n in todo if self.strategies[n].fits}
            if not todo:
                continue
            chunks = chunks_of(self.cache.stamps(run), self.opts.chunk_frames)
            if chunks:
                joins.append((run, fps, todo, chunks))
            parts: list[Chunk | None] = [*chunks] if chunks else [None]
            for chunk in parts:
                left = todo if chunk is None else self._chunk_todo(run, fps, todo, chunk)
                key = (
                    run.name
                    if chunk is None
                    else f"{run.name}{CHUNK_MARK}{chunk.index + 1}/{chunk.count}"
                )
                if left:
                    tasks.append(Task(key, _LabelTask(run, fps, left, fitted, chunk)))
        for outcome in self._run(tasks, "labels").values():
            for name, seconds in (outcome.value or {}).items():
                self.seconds[f"label:{name}"] += seconds
        for run, fps, todo, chunks in joins:
            if run.name not in self.failed:
                h, w = cast(list[int], self.cache.key["grid_shape"])
                for name in todo:
                    join_chunks(self.out, name, run, chunks, fps[name], (h, w))

    def _chunk_todo(
        self, run: Run, fps: dict[str, str], todo: list[str], chunk: Chunk
    ) -> list[str]:
        """The strategies whose shard of this chunk is not written yet (a restart goes on)."""
        return [n for n in todo if not chunk_done(self.out, n, run, fps[n], chunk)]

    def _fail(self, run: Run, exc: BaseException) -> None:
        self._fail_message(run.name, f"{type(exc).__name__}: {exc}")

    def _fail_message(self, run: str, message: str) -> None:
        self.failed[run] = message
        log.error("run %s failed: %s", run, message)

    # --- summary ---------------------------------------------------------------------------

    def summary(self, runs: list[Run], split: dict[str, list[str]]) -> dict[str, Any]:
        per: dict[str, Any] = {}
        for name, strategy in self.strategies.items():
            tally, dropped = LabelTally(), Counter[str]()
            for run in runs:
                side = shard_path(self.out, name, run).with_suffix(".json")
                if run.name in self.failed or not side.is_file():
                    continue
                data = _read_json(side)
                tally.merge(LabelTally.from_dict(data["tally"]))
                dropped.update(data["dropped"])
            entry: dict[str, Any] = {
                "frames": tally.frames,
                "frames_dropped": dict(sorted(dropped.items())),
            }
            entry.update(tally.report())
            if strategy.segmenter is not None:
                entry["segmenter"] = strategy.segmenter.name
                entry["upper_bound"] = bool(strategy.segmenter.upper_bound)
            per[name] = entry
        return {
            "strategies": per,
            "runs": [r.name for r in runs],
            "split": split,
            "failed": self.failed,
            "backbone": self.cache.key,
            "cache": str(self.cache.root.resolve()),
            "seconds": {k: round(v, 3) for k, v in sorted(self.seconds.items())},
        }


class _Once:
    """Runs a function once (the fit, from whichever point first finds its inputs ready),
    timing it; an error it raises is kept for :meth:`raise_error`, so a fit that fails while
    other tasks are in flight lets them finish first, as they did before the fit moved."""

    def __init__(self) -> None:
        self.done = False
        self.seconds = 0.0
        self.error: Exception | None = None

    def __call__(self, function: Callable[[], None]) -> None:
        if self.done:
            return
        self.done = True
        t0 = time.perf_counter()
        try:
            function()
        except Exception as exc:  # raised again once the phase is over
            self.error = exc
        finally:
            self.seconds = time.perf_counter() - t0

    def raise_error(self) -> None:
        if self.error is not None:
            raise self.error


def _config_json(strategy: LabelStrategy) -> Any:
    try:
        return asdict(strategy.config)
    except TypeError:
        return repr(strategy.config)


def _read_json(path: Path) -> Any:
    return read_json(path, "delete it and rerun flint label: the run is labelled again")


def _print_summary(summary: dict[str, Any]) -> None:
    cols = [
        "frames",
        "positive",
        "negative",
        "abstain",
        "positive_precision",
        "negative_precision",
        "coverage",
    ]
    print(f"{'strategy':<10}" + "".join(f"{c:>20}" for c in cols))
    for name, entry in summary["strategies"].items():
        mark = " (upper bound)" if entry.get("upper_bound") else ""
        cells = "".join(f"{_fmt(entry.get(c)):>20}" for c in cols)
        print(f"{name:<10}{cells}{mark}")
        if entry["frames_dropped"]:
            print(f"{'':<10}dropped: {entry['frames_dropped']}")
    print("seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in summary["seconds"].items()))
    if summary["failed"]:
        for run, msg in summary["failed"].items():
            print(f"FAILED {run}: {msg}")


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    return f"{value:.3f}" if isinstance(value, float) else str(value)


@hookimpl
def register_commands(register: Register) -> None:
    register(LabelCommand)
