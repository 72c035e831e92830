"""The tasks of ``flint eval``: one per log (driven cost) or per RELLIS-3D sequence (zero-shot).

Each task runs the backbone once per frame for every head (the backbone is the cost; a head is
a small MLP) and returns what the command merges: per-frame percentiles, or the sampled pixels.
Every random draw depends on the log alone (driven cost: a stream seeded by ``seed`` per log)
or on the frame's index in the dataset (zero-shot's pixel sample), never on which tasks ran
before in the same process, so any executor gives the same figures.
"""

from __future__ import annotations

import logging
import resource
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from flint.assemble import build_config_for, build_plugin, top_level_options
from flint.core.driven_cost import SKIP_UNKNOWN, driven_cost_percentile
from flint.core.errors import ConfigError, SkipFrame, SourceError
from flint.core.interfaces import Backbone, FrameSource, Head
from flint.core.ipm import GridSpec
from flint.core.labels import patch_share
from flint.core.pipeline import Pipeline
from flint.core.registry import Registry
from flint.evaluate.heads import head_probabilities, load_heads
from flint.evaluate.options import DrivenCostOptions, ZeroShotOptions
from flint.evaluate.zero_shot import PixelPool, upsample
from flint.executor import Work
from flint.io.bag_reader import open_bag
from flint.io.rellis3d import RELLIS_IDS, Rellis3D
from flint.label.runs import Run

log = logging.getLogger(__name__)

SKIP_WARNINGS = 3
"""Unreadable frames a zero-shot task warns about one by one; eval.json lists them all."""


@dataclass
class EvalLive:
    """What an evaluation task works with: built by the command here, once per worker process
    elsewhere (from :class:`EvalWork`)."""

    registry: Registry
    cfg: DictConfig
    opts: Any
    backbone: Backbone
    heads: dict[str, Head]


@dataclass
class EvalWork(Work):
    """The composed config of an evaluation as plain data (every task builds from it)."""

    cfg: dict[str, Any]
    frame_progress: bool = False
    """Per-log frame bars (only where the tasks run in the command's process)."""
    options: ClassVar[type]

    def setup(self) -> EvalLive:
        registry = Registry.load()
        cfg = OmegaConf.create(self.cfg)
        opts = top_level_options(self.options, cfg)
        backbone = build_plugin(registry, "backbone", cfg.backbone)
        return EvalLive(registry, cfg, opts, backbone, load_heads(list(opts.heads), backbone))


def plain_config(cfg: DictConfig) -> dict[str, Any]:
    """A composed config as a resolved plain dict, without the executor (it changes no result)."""
    raw = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(raw, dict)
    return {str(k): v for k, v in raw.items() if k != "executor"}


# --- driven cost -------------------------------------------------------------------------------


@dataclass
class LogScores:
    """One log's driven-cost percentiles per head and baseline, and what it cost."""

    scores: dict[str, list[float]]
    ms: list[float] = field(default_factory=list)
    """Milliseconds per evaluated frame (backbone and every head)."""
    peak_rss_mb: float = 0.0
    """Peak memory of the process that ran it."""


class DrivenCostWork(EvalWork):
    """One log's driven-cost percentiles (args: the :class:`Run`)."""

    options = DrivenCostOptions

    def run(self, live: EvalLive, run: Run) -> LogScores:
        opts: DrivenCostOptions = live.opts
        node = OmegaConf.merge(live.cfg.source, {"path": str(run.path)})
        assert isinstance(node, DictConfig)
        if "ground_truth" in opts.baselines and "ground_truth_topics" in node:
            with open_bag(run.path) as bag:
                if "/gt/traversable" in bag.topics:
                    node.ground_truth_topics = {"traversable": "/gt/traversable"}
        source = build_plugin(live.registry, "source", node)
        grid = build_config_for(GridSpec, live.cfg.costmap)
        scores = LogScores({n: [] for n in [*live.heads, *opts.baselines]})
        _score_log(source, Pipeline(live.backbone, live.heads, grid), opts, scores, self)
        scores.peak_rss_mb = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
        return scores


def _score_log(
    source: FrameSource,
    pipeline: Pipeline,
    opts: DrivenCostOptions,
    out: LogScores,
    work: EvalWork,
) -> None:
    rng = np.random.default_rng(opts.seed)  # per log: its figures do not depend on the others
    done = 0
    bar = tqdm(
        source.frames(),
        desc=f"driven-cost {getattr(source, 'path', '')}",
        unit="frame",
        disable=not work.frame_progress,
    )
    for i, frame in enumerate(bar):
        if i % opts.every or frame.T_odom_base is None:
            continue
        if opts.max_frames and done >= opts.max_frames:
            break
        try:
            future = source.future(frame.stamp_ns, opts.horizon_s)
        except SkipFrame:
            continue
        driven = future.positions()[:, :2]
        t0 = time.perf_counter()
        estimate = pipeline.process([frame])[0]
        elapsed = (time.perf_counter() - t0) * 1000
        costmaps = dict(estimate.costmaps)
        costmaps.update(baseline_costmaps(pipeline, frame, estimate, opts, rng))
        seed = int(rng.integers(2**31))
        for name, values in out.scores.items():
            if name in costmaps:
                values.append(
                    driven_cost_percentile(
                        costmaps[name],
                        driven,
                        frame.T_odom_base,
                        opts.alternatives,
                        rng=seed,
                        unknown=SKIP_UNKNOWN,
                        tie_weight=opts.tie_weight,
                    )
                )
        out.ms.append(elapsed)
        done += 1
    bar.close()


def baseline_costmaps(
    pipeline: Pipeline, frame: Any, estimate: Any, opts: DrivenCostOptions, rng: np.random.Generator
) -> dict[str, Any]:
    """Costmaps of the baselines, through the same IPM as the heads."""
    shape = next(iter(estimate.probabilities.values())).shape
    probs: dict[str, np.ndarray] = {}
    if "random" in opts.baselines:
        probs["random"] = rng.random(shape).astype(np.float32)
    gt = frame.ground_truth.get("traversable")
    if "ground_truth" in opts.baselines and gt is not None:
        trav, non = patch_share(gt == 1, shape), patch_share(gt == 0, shape)
        known = trav + non
        probs["ground_truth"] = np.where(
            known > 0.05, trav / np.maximum(known, 1e-6), np.nan
        ).astype(np.float32)
    projector = pipeline.projector(frame)
    return {n: projector.project(p, frame.stamp_ns, frame.T_odom_base) for n, p in probs.items()}


# --- zero-shot ---------------------------------------------------------------------------------

LUTS = ("as_configured", "mud_puddle_traversable")
"""The two collapses zero-shot reports: as configured, and mud and puddle drivable."""

SheetRow = tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]


def collapse_luts(collapse: dict[str, int]) -> dict[str, np.ndarray]:
    """RELLIS-3D id -> 1 / 0 / 255 of both collapses (:data:`LUTS`)."""
    return {
        "as_configured": _collapse_lut(collapse),
        "mud_puddle_traversable": _collapse_lut({**collapse, "mud": 1, "puddle": 1}),
    }


def _collapse_lut(collapse: dict[str, int]) -> np.ndarray:
    unknown = sorted(set(collapse) - set(RELLIS_IDS))
    bad = {k: v for k, v in collapse.items() if v not in (0, 1, 255)}
    if unknown or bad:
        raise ConfigError(
            f"collapse: unknown RELLIS-3D classes {unknown} or values {bad} (classes: "
            f"{', '.join(RELLIS_IDS)}; values 1, 0, 255)"
        )
    lut = np.full(256, 255, np.uint8)
    for name, value in collapse.items():
        lut[RELLIS_IDS[name]] = value
    return lut


@dataclass
class SequencePixels:
    """One block of the dataset's frames: each collapse's sampled pixels, the overlay rows."""

    pools: dict[str, PixelPool]
    sheet: list[SheetRow]
    skipped: list[str] = field(default_factory=list)
    """Why each unreadable frame was left out (a corrupt image or label)."""


class ZeroShotWork(EvalWork):
    """The sampled pixels of frames [start, stop) of the dataset (args: the pair), one
    sequence's frames in order."""

    options = ZeroShotOptions

    def run(self, live: EvalLive, span: tuple[int, int]) -> SequencePixels:
        opts: ZeroShotOptions = live.opts
        start, stop = span
        luts = collapse_luts(opts.collapse)
        dataset = Rellis3D(opts.data, split=opts.split or None)
        dataset.samples = dataset.samples[start:stop]
        pools = {k: PixelPool(opts.pixels_per_frame, opts.seed, frames=start) for k in luts}
        sheet: list[SheetRow] = []
        skipped: list[str] = []

        def skip(_: object, exc: SourceError) -> None:
            """Leave the frame out, keeping the next frames' pixel samples where they were."""
            if len(skipped) < SKIP_WARNINGS:
                log.warning("zero-shot: leaving out a frame: %s", exc)
            skipped.append(str(exc))
            for pool in pools.values():
                pool.frames += 1  # the index of each frame's seeded pixel sample

        bar = tqdm(
            dataset.frames(skip),
            total=stop - start,
            desc="zero-shot",
            unit="frame",
            disable=not self.frame_progress,
        )
        for frame in bar:
            i = start + frame.seq
            ids = frame.ground_truth["rellis_id"]
            probs = head_probabilities(live.heads, live.backbone.extract([frame.image]).features)
            dense = {n: upsample(p, *ids.shape) for n, p in probs.items()}
            for key, lut in luts.items():
                pools[key].add(lut[ids], dense)
            if i < opts.overlays:
                sheet.append((frame.image, luts["as_configured"][ids], probs))
        bar.close()
        return SequencePixels(pools, sheet, skipped)


def sequence_spans(dataset: Rellis3D, total: int) -> list[tuple[str, int, int]]:
    """(sequence, start, stop) of each run of consecutive frames of one sequence in the first
    ``total`` frames of ``dataset``."""
    spans: list[tuple[str, int, int]] = []
    for i, sample in enumerate(dataset.samples[:total]):
        if spans and spans[-1][0] == sample.sequence:
            spans[-1] = (sample.sequence, spans[-1][1], i + 1)
        else:
            spans.append((sample.sequence, i, i + 1))
    return spans


def merge_pixels(parts: list[SequencePixels]) -> dict[str, PixelPool]:
    """The dataset's pools from its blocks' pools, in frame order (what one pass would hold)."""
    merged: dict[str, PixelPool] = {}
    for part in parts:
        for key, pool in part.pools.items():
            into = merged.setdefault(key, PixelPool(pool.pixels_per_frame, pool.seed))
            into.labels += pool.labels
            for head, scores in pool.scores.items():
                into.scores.setdefault(head, []).extend(scores)
            into.frames += len(pool.labels)  # one entry per frame
    return merged
