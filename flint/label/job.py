"""One run's labels for every strategy: an independent task (a cluster runs many at once).

The run's features come from the cache; its frames are read again for what strategies look at
(image, ground truth, pose), with the future poses over each strategy's horizon. A frame is
dropped for a strategy, and counted by reason, when the robot stands still there, when the log
ends before the horizon or when the odometry jumps inside it. Each strategy's labels of the run
are one shard, ``<out>/labels/<strategy>/<run>.safetensors`` (``labels`` (N, h, w) int8,
``rows`` (N,) int64 into the run's feature file, ``stamps_ns``), with a JSON sidecar of its
counts; both are written atomically once the run is done, so a killed run leaves nothing.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from flint.core.errors import PluginError, SkipFrame, SourceError
from flint.core.interfaces import FrameSource, LabelSample, LabelStrategy
from flint.core.robot import RobotGeometry
from flint.core.trajectory import Trajectory, check_continuous, stationary
from flint.core.types import FeatureGrid, Frame, PatchLabels
from flint.executor.timeline import mark
from flint.label.cache import FeatureCache
from flint.label.quality import LabelTally
from flint.label.runs import Run
from flint.label.store import read_metadata, read_tensors, write_atomic, write_json_atomic

STATIONARY = "stationary"
NO_FEATURES = "no cached features"


@dataclass
class DropRules:
    """When a frame is not labelled."""

    min_speed_m_s: float = 0.1
    """Slower than this counts as standing still."""
    min_stationary_s: float = 1.0
    """Standing still longer than this drops the frames of the stretch."""


@dataclass
class RunLabels:
    """One strategy's labels of one run (or of a chunk of it), as the shard stores them."""

    labels: list[np.ndarray] = field(default_factory=list)
    rows: list[int] = field(default_factory=list)
    stamps: list[int] = field(default_factory=list)
    tally: LabelTally = field(default_factory=LabelTally)
    frame_tallies: list[dict[str, float]] = field(default_factory=list)
    """Each labelled frame's own tally, in order (kept for a chunk: added up again in the same
    order when the chunks are joined, the run's sums come out bit for bit)."""
    dropped: Counter[str] = field(default_factory=Counter)
    seconds: float = 0.0

    def add(self, labels: np.ndarray, row: int, stamp: int, traversable: np.ndarray | None) -> None:
        frame = LabelTally()
        frame.add(labels, traversable)
        self.tally.merge(frame)
        self.frame_tallies.append(frame.as_dict())
        self.labels.append(labels)
        self.rows.append(row)
        self.stamps.append(stamp)


@dataclass(frozen=True)
class Chunk:
    """Part ``index`` of ``count`` of a run: the frames stamped in ``[start_ns, end_ns)``
    (None: open-ended), labelled as a task of its own (``flint label chunk_frames=N``)."""

    index: int
    count: int
    start_ns: int | None
    end_ns: int | None

    @property
    def last(self) -> bool:
        return self.index == self.count - 1

    def holds(self, stamp: int) -> bool:
        return (self.start_ns is None or stamp >= self.start_ns) and (
            self.end_ns is None or stamp < self.end_ns
        )


def chunks_of(stamps: np.ndarray, chunk_frames: int) -> list[Chunk]:
    """The chunks of ``chunk_frames`` cached frames each that cover a run (one, unchunked, for
    ``chunk_frames`` 0 or a run no longer than that); together they hold every stamp."""
    n = len(stamps)
    if chunk_frames <= 0 or n <= chunk_frames:
        return []
    starts = list(range(0, n, chunk_frames))
    edges = [None, *(int(stamps[i]) for i in starts[1:]), None]
    return [Chunk(k, len(starts), edges[k], edges[k + 1]) for k in range(len(starts))]


def shard_path(out: Path, strategy: str, run: Run) -> Path:
    return out / "labels" / strategy / f"{run.name}.safetensors"


def chunk_path(out: Path, strategy: str, run: Run, chunk: Chunk) -> Path:
    return (
        out
        / "labels"
        / strategy
        / ".chunks"
        / f"{run.name}.{chunk.index}-of-{chunk.count}.safetensors"
    )


def chunk_fingerprint(fingerprint: str, chunk: Chunk) -> str:
    return f"{fingerprint}:{chunk.index}/{chunk.count}:{chunk.start_ns}:{chunk.end_ns}"


def chunk_done(out: Path, strategy: str, run: Run, fingerprint: str, chunk: Chunk) -> bool:
    meta = read_metadata(chunk_path(out, strategy, run, chunk))
    return meta is not None and meta.get("fingerprint") == chunk_fingerprint(fingerprint, chunk)


def shard_done(out: Path, strategy: str, run: Run, fingerprint: str) -> bool:
    meta = read_metadata(shard_path(out, strategy, run))
    return meta is not None and meta.get("fingerprint") == fingerprint


def label_run(
    run: Run,
    source: FrameSource,
    strategies: Mapping[str, LabelStrategy],
    cache: FeatureCache,
    out: Path,
    fingerprints: Mapping[str, str],
    *,
    robot: RobotGeometry,
    drop: DropRules,
    progress: bool = True,
    total: int | None = None,
    chunk: Chunk | None = None,
) -> dict[str, RunLabels]:
    """Label ``run`` (or only its ``chunk``) with every strategy and write their shards (or
    chunk shards, joined by :func:`join_chunks`); returns what was written."""
    cached = cache.load(run)
    rows = cached.index_of()
    hood = cached.hood
    results = {name: RunLabels() for name in strategies}
    frames = source.frames()
    total = total or len(cached.stamps_ns)
    bar = tqdm(frames, desc=f"labels {run.name}", unit="frame", total=total, disable=not progress)
    still: Callable[[int], bool] | None = None
    for frame in bar:
        if chunk is not None and not chunk.holds(frame.stamp_ns):
            if chunk.end_ns is not None and frame.stamp_ns >= chunk.end_ns:
                break  # a log's frames come in time order: the rest are later chunks'
            continue
        if still is None:
            mark(f"labels {run.name}: first frame")
            odometry = source.odometry()  # the whole track, lowered once
            _check_horizons(run, odometry, strategies)
            still = _stationary_lookup(odometry, drop)
        row = rows.get(frame.stamp_ns)
        if row is None or still(frame.stamp_ns):
            reason = NO_FEATURES if row is None else STATIONARY
            for res in results.values():
                res.dropped[reason] += 1
            continue
        features = FeatureGrid(
            cached.features[row : row + 1].float(), str(cache.key["backbone_id"])
        )
        samples: dict[float, LabelSample | str] = {}
        for name, strategy in strategies.items():
            res = results[name]
            sample = samples.get(strategy.horizon_s)
            if sample is None:
                sample = _sample(frame, source, strategy.horizon_s, features, robot, hood)
                samples[strategy.horizon_s] = sample
            if isinstance(sample, str):
                res.dropped[sample] += 1
                continue
            t0 = time.perf_counter()
            labels = _checked(strategy.label(sample), name, sample.grid_shape)
            res.seconds += time.perf_counter() - t0
            res.add(labels.labels, row, frame.stamp_ns, frame.ground_truth.get("traversable"))
    bar.close()
    for name, res in results.items():
        if chunk is None or chunk.last:  # the last chunk has read the whole log
            for reason, n in source.stats.skipped.items():
                res.dropped[reason] += n
        if chunk is None:
            _write_shard(out, name, run, res, fingerprints[name], cached.grid_shape)
        else:
            _write_chunk(out, name, run, res, fingerprints[name], chunk, cached.grid_shape)
    return results


def join_chunks(
    out: Path,
    strategy: str,
    run: Run,
    chunks: list[Chunk],
    fingerprint: str,
    grid_shape: tuple[int, int],
) -> None:
    """The run's shard from its chunk shards, as labelling it whole would have written it
    (labels in frame order, its counts added up frame by frame in the same order); the chunk
    files are removed once it is written."""
    res = RunLabels()
    paths = [chunk_path(out, strategy, run, c) for c in chunks]
    for path in paths:
        tensors, _ = read_tensors(path)
        side = json.loads(path.with_suffix(".json").read_text())
        res.labels += list(tensors["labels"].numpy())
        res.rows += tensors["rows"].tolist()
        res.stamps += tensors["stamps_ns"].tolist()
        for frame in side["frame_tallies"]:
            res.tally.merge(LabelTally.from_dict(frame))
        res.dropped.update(side["dropped"])
    _write_shard(out, strategy, run, res, fingerprint, grid_shape)
    for path in paths:
        path.unlink(missing_ok=True)
        path.with_suffix(".json").unlink(missing_ok=True)


def _sample(
    frame: Frame,
    source: FrameSource,
    horizon_s: float,
    features: FeatureGrid,
    robot: RobotGeometry,
    hood: np.ndarray | None,
) -> LabelSample | str:
    """The strategies' view of a frame, or the reason it cannot be labelled."""
    future: Trajectory | None = None
    if horizon_s > 0:
        try:
            future = source.future(frame.stamp_ns, horizon_s)
            check_continuous(future)
        except SkipFrame as skip:
            return skip.reason
    exclude = hood if hood is not None and hood.shape == frame.image.shape[:2] else None
    return LabelSample(frame, features.grid_shape, features, future, robot, exclude)


def _checked(labels: object, name: str, grid_shape: tuple[int, int]) -> PatchLabels:
    if not isinstance(labels, PatchLabels):
        raise PluginError(
            f"label strategy '{name}' returned {type(labels).__name__}, not PatchLabels"
        )
    if labels.labels.shape != tuple(grid_shape):
        raise PluginError(
            f"label strategy '{name}' returned labels of shape {labels.labels.shape} for a "
            f"{tuple(grid_shape)} patch grid: labels must match sample.grid_shape"
        )
    return labels


def _check_horizons(
    run: Run, odometry: Trajectory | None, strategies: Mapping[str, LabelStrategy]
) -> None:
    """A log shorter than a strategy's horizon cannot give it one label: say so, by name."""
    if odometry is None:
        return
    for name, strategy in strategies.items():
        if strategy.horizon_s > 0 and odometry.duration_s < strategy.horizon_s:
            raise SourceError(
                f"{run.path} holds {odometry.duration_s:.1f} s of odometry, shorter than the "
                f"{strategy.horizon_s} s horizon of {name}: label longer logs (or lower "
                f"strategy.{name}.horizon_s)"
            )


def _stationary_lookup(odometry: Trajectory | None, drop: DropRules) -> Callable[[int], bool]:
    """stamp -> whether the robot stands still there (never, without odometry)."""
    if odometry is None or len(odometry) < 2:
        return lambda stamp: False
    finite = np.isfinite(odometry.poses).all(axis=(1, 2))
    track = Trajectory(odometry.stamps_ns[finite], odometry.poses[finite])
    flags = stationary(track, drop.min_speed_m_s, drop.min_stationary_s)
    stamps = track.stamps_ns

    def still(stamp: int) -> bool:
        i = int(np.clip(np.searchsorted(stamps, stamp), 0, len(stamps) - 1))
        j = max(i - 1, 0)
        k = i if abs(int(stamps[i]) - stamp) <= abs(int(stamps[j]) - stamp) else j
        return bool(flags[k])

    return still


def _write_shard(
    out: Path, name: str, run: Run, res: RunLabels, fingerprint: str, grid_shape: tuple[int, int]
) -> None:
    path = shard_path(out, name, run)
    write_json_atomic(  # the sidecar first: the shard is what marks the run done
        path.with_suffix(".json"),
        {"tally": res.tally.as_dict(), "dropped": dict(sorted(res.dropped.items()))},
    )
    meta = {"fingerprint": fingerprint, "strategy": name, "run": run.name}
    write_atomic(path, _tensors(res, grid_shape), meta)


def _write_chunk(
    out: Path,
    name: str,
    run: Run,
    res: RunLabels,
    fingerprint: str,
    chunk: Chunk,
    grid_shape: tuple[int, int],
) -> None:
    path = chunk_path(out, name, run, chunk)
    side = {"frame_tallies": res.frame_tallies, "dropped": dict(sorted(res.dropped.items()))}
    write_json_atomic(path.with_suffix(".json"), side)
    meta = {"fingerprint": chunk_fingerprint(fingerprint, chunk), "strategy": name}
    write_atomic(path, _tensors(res, grid_shape), {**meta, "run": run.name})


def _tensors(res: RunLabels, grid_shape: tuple[int, int]) -> dict[str, torch.Tensor]:
    h, w = grid_shape
    labels = np.stack(res.labels) if res.labels else np.zeros((0, h, w), np.int8)
    return {
        "labels": torch.from_numpy(np.ascontiguousarray(labels, dtype=np.int8)),
        "rows": torch.tensor(res.rows, dtype=torch.int64),
        "stamps_ns": torch.tensor(res.stamps, dtype=torch.int64),
    }
