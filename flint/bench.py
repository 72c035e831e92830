"""``flint bench``: how fast the whole per-frame path runs on this machine, stage by stage.

Synthetic JPEG frames (no bag needed) go through the real pipeline: decode, preprocess, the
backbone once, N heads (random weights: for timing only), IPM and the configured sinks. Every
variant (backbone runtime x thread count x prefetch depth) runs in every repeat, interleaved
and in rotating order, next to an fp32 matmul of this machine, so ratios come from one run
even on a busy machine. Each figure is the min and the median over the repeats of the
per-frame mean of one repeat.
"""

from __future__ import annotations

import contextlib
import logging
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from flint.bench_frames import SyntheticConfig, SyntheticFrameSource
from flint.bench_measure import backbone_flops, head_costs, head_flops, machine, matmul_gflops
from flint.bench_ops import breakdowns
from flint.core.errors import ConfigError, PluginError
from flint.core.heads import MLPHead, resolve_precision
from flint.core.interfaces import Backbone, CostmapSink
from flint.core.ipm import GridSpec, GroundProjector
from flint.core.pipeline import Pipeline
from flint.core.registry import Registry
from flint.core.timing import StageTimer
from flint.plugins.commands import build_config_for
from flint.runtime import accelerate, feature_cosine, get_runtime
from flint.testing import random_head

log = logging.getLogger(__name__)

RANDOM_WEIGHTS = "random"
"""``backbone.weights=random``: a randomly initialised model, for timing without the weights."""

_GROUPS = ("backbone", "costmap", "sink")


@dataclass
class BenchOptions:
    """Options of ``flint bench`` (lists are compared against each other in one run)."""

    runtime: list[str] = field(default_factory=lambda: ["eager"])
    """Backbone runtimes to compare (flint.runtime); the first is the baseline of the ratios."""
    threads: list[int] = field(default_factory=lambda: [2])
    """torch / runtime intra-op thread counts to compare (0 = torch's default)."""
    prefetch: list[int] = field(default_factory=lambda: [0])
    """Frames decoded ahead on a second thread (0 = none), to compare."""
    overlap: list[bool] = field(default_factory=lambda: [False])
    """Heads, IPM and sinks on a second thread while the backbone encodes the next frame."""
    heads: int = 4
    """Random MLP heads (D -> 512 -> 1) on the shared backbone pass; timing only."""
    head_precision: str = "auto"
    """Precision of the fused heads, as ``flint run head_precision=`` (fp32, bf16, auto)."""
    resolution: list[int] = field(default_factory=list)
    """Backbone input [H, W] or [S] (square); empty = the backbone config's input_size."""
    batch: int = 1
    """Frames per backbone pass."""
    warmup: int = 3
    """Untimed batches per variant before the repeats (compilation, caches)."""
    repeats: int = 5
    """Timed rounds; every figure is the min and median over them."""
    frames: int = 20
    """Frames per variant per round."""
    image_size: list[int] = field(default_factory=lambda: [720, 1280])
    """[H, W] of the synthetic camera images."""
    frame_encoding: str = "jpeg"
    """How the synthetic frames arrive: jpeg (decoded every frame), or raw bgr8 / rgb8."""
    matmul_size: int = 2048
    """n of the n x n fp32 matmul that measures the machine's GFLOP/s."""
    cosine_frames: int = 2
    """Frames on which each runtime's features are compared with fp32 eager."""
    out: str = ""
    """Write the JSON report to this path (empty = print only)."""
    scratch: str = ""
    """Folder for sink output and random weights (empty = a temporary folder, removed)."""
    breakdown: bool = False
    """Also profile the backbone (eager, and OpenVINO runtimes compared): ms and GFLOP/s per
    operator kind (matmul, attention, convolution, the rest)."""
    progress: bool = True
    log_level: str = "WARNING"

    @classmethod
    def from_config(cls, cfg: DictConfig) -> BenchOptions:
        """The top-level keys of the bench config; a single value is accepted for a list."""
        raw = OmegaConf.to_container(cfg, resolve=False)
        assert isinstance(raw, dict)
        opts = {k: v for k, v in raw.items() if k not in _GROUPS}
        for f in fields(cls):
            if f.name in opts and _is_list(f.type) and not isinstance(opts[f.name], list):
                opts[f.name] = [opts[f.name]]
        options: BenchOptions = build_config_for(cls, OmegaConf.create(opts))
        options.check()
        return options

    def check(self) -> None:
        for name in self.runtime:
            get_runtime(name)
        positive = {"repeats": self.repeats, "frames": self.frames, "batch": self.batch}
        bad = [f"{k}={v}" for k, v in positive.items() if v < 1]
        if bad or self.heads < 1 or len(self.resolution) > 2:
            raise ConfigError(
                f"flint bench needs repeats, frames, batch and heads >= 1 and resolution [H, W] "
                f"or [S]; got {', '.join(bad) or f'heads={self.heads}, resolution={self.resolution}'}"
            )


def _is_list(annotation: Any) -> bool:
    return str(annotation).startswith("list")


@dataclass
class Variant:
    """One measured configuration and its backbone, compiled for it."""

    runtime: str
    threads: int
    prefetch: int
    overlap: bool
    backbone: Backbone
    build_s: float
    cosine: dict[str, float]

    @property
    def label(self) -> str:
        extra = f"+prefetch{self.prefetch}" if self.prefetch else ""
        extra += "+overlap" if self.overlap else ""
        return f"{self.runtime}@{self.threads}t{extra}"


@dataclass
class Measurements:
    """Everything timed, for :mod:`flint.bench_report`."""

    options: BenchOptions
    backbone: dict[str, Any]
    heads: dict[str, Any]
    variants: list[Variant]
    rounds: dict[str, list[dict[str, float]]]
    """Per variant label, per repeat: ms per frame by stage, and ``frame`` (wall)."""
    matmul: dict[int, list[float]]
    """Per thread count, per repeat: fp32 matmul GFLOP/s."""
    head_costs: dict[int, dict[str, Any]]
    machine: dict[str, Any]
    failed: dict[str, str] = field(default_factory=dict)
    """Runtimes that could not be built or run here, with the reason (not timed)."""
    backbone_ops: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    """``breakdown=true``: per runtime (eager, OpenVINO ones), ms and GFLOP/s per operator kind."""


def run_bench(registry: Registry, cfg: DictConfig) -> Measurements:
    """Build every variant, time them in interleaved rounds, return the raw measurements."""
    opts = BenchOptions.from_config(cfg)
    with _scratch(opts.scratch) as scratch:
        OmegaConf.update(cfg, "scratch", str(scratch), force_add=True)
        _set_threads(opts.threads[0])
        base, info = build_backbone(registry, cfg.backbone, opts, scratch)
        source = SyntheticFrameSource(
            SyntheticConfig(image_size=list(opts.image_size), encoding=opts.frame_encoding)
        )
        heads = {
            f"random{i}": random_head(base, seed=i, strategy="random") for i in range(opts.heads)
        }
        grid: GridSpec = build_config_for(GridSpec, cfg.costmap)
        variants, failed = build_variants(base, opts, source)
        info["gflop_per_frame"] = backbone_flops(base, opts.batch) / 1e9
        heads_info = _heads_info(heads, base, opts.head_precision)
        sinks = _sinks(registry, cfg)
        pipelines = {
            v.label: Pipeline(v.backbone, heads, grid, sinks, head_precision=opts.head_precision)
            for v in variants
        }
        _warm_up(variants, pipelines, source, opts)
        rounds, matmul = time_rounds(variants, pipelines, source, opts)
        projector = GroundProjector(grid, source.camera, source.T_base_camera, base.grid_shape)
        costs = _head_costs(heads, base, source, projector, opts)
        ops = {}
        if opts.breakdown:
            _set_threads(opts.threads[0])
            ops = breakdowns(base, [v.runtime for v in variants], failed)
    return Measurements(
        opts, info, heads_info, variants, rounds, matmul, costs, machine(), failed, ops
    )


@contextlib.contextmanager
def _scratch(path: str) -> Iterator[Path]:
    if path:
        Path(path).mkdir(parents=True, exist_ok=True)
        yield Path(path)
        return
    with tempfile.TemporaryDirectory(prefix="flint-bench-") as tmp:
        yield Path(tmp)


_DEFAULT_THREADS = torch.get_num_threads()


def _set_threads(threads: int) -> None:
    """``threads`` intra-op threads; 0 = torch's default for this machine."""
    torch.set_num_threads(threads if threads > 0 else _DEFAULT_THREADS)


def build_backbone(
    registry: Registry, node: DictConfig, opts: BenchOptions, scratch: Path
) -> tuple[Backbone, dict[str, Any]]:
    """The eager backbone of ``node`` (random weights on request) and its description."""
    if OmegaConf.is_missing(node, "weights"):
        raise ConfigError(
            f"backbone {node.name} needs weights: backbone.weights=PATH, or "
            f"backbone.weights={RANDOM_WEIGHTS} to time it without them (features meaningless)"
        )
    raw = OmegaConf.to_container(node, resolve=True)
    assert isinstance(raw, dict)
    options = {str(k): v for k, v in raw.items()}
    options["runtime"] = "eager"
    if opts.resolution:
        res = list(opts.resolution)
        options["input_size"] = res * 2 if len(res) == 1 else res
    name = str(options.get("name"))
    weights = options.get("weights")
    label = "packaged" if weights is None else str(weights)
    if weights == RANDOM_WEIGHTS:
        options["weights"] = str(random_weights(registry.get("backbone", name), scratch))
        label = "RANDOM (timing only: the features mean nothing)"
    t0 = time.perf_counter()
    backbone: Backbone = registry.create("backbone", name, options)
    info = {
        "name": name,
        "weights": label,
        "input_size": list(backbone.input_size),
        "feature_dim": backbone.feature_dim,
        "grid": list(backbone.grid_shape),
        "load_s": time.perf_counter() - t0,
    }
    return backbone, info


def random_weights(cls: type, scratch: Path) -> Path:
    """A Hugging Face directory with a randomly initialised model of ``cls``'s architecture
    (seed 0), loaded through the backbone's real weight loader."""
    from flint.plugins.dinov3 import DinoV3ViTS16

    if not (isinstance(cls, type) and issubclass(cls, DinoV3ViTS16)):
        raise ConfigError(
            f"weights={RANDOM_WEIGHTS} is for the DINOv3 backbones; {cls.__name__} brings its own"
        )
    import transformers

    torch.manual_seed(0)
    model = transformers.DINOv3ViTModel(cls.reference_config())
    path = scratch / "random-weights"
    model.save_pretrained(path)
    return path


def build_variants(
    base: Backbone, opts: BenchOptions, source: SyntheticFrameSource
) -> tuple[list[Variant], dict[str, str]]:
    """Every runtime x threads x prefetch x overlap combination; each runtime is compiled per
    thread count and checked against fp32 eager on ``cosine_frames`` frames. A runtime that
    cannot be built here (missing package, unsupported model) is reported, not fatal."""
    images = source.images[: max(1, opts.cosine_frames)]
    variants: list[Variant] = []
    failed: dict[str, str] = {}
    for threads in opts.threads:
        _set_threads(threads)
        reference = base.extract(images).features
        for runtime in opts.runtime:
            t0 = time.perf_counter()
            try:
                fast = accelerate(base, runtime, calibration=source.images)
            except PluginError as exc:
                failed[f"{runtime}@{threads}t"] = str(exc)
                log.warning("not timing %s: %s", runtime, exc)
                continue
            build_s = time.perf_counter() - t0
            cosine = feature_cosine(reference, fast.extract(images).features)
            variants += [
                Variant(runtime, threads, depth, overlap, fast, build_s, cosine)
                for depth in opts.prefetch
                for overlap in opts.overlap
            ]
    if not variants:
        raise PluginError(f"no runtime could be built: {failed}")
    return variants, failed


def _sinks(registry: Registry, cfg: DictConfig) -> list[CostmapSink]:
    node = cfg.get("sink") or {}
    return [registry.create("sink", sub.get("name", n), sub) for n, sub in node.items()]


def _heads_info(heads: dict[str, MLPHead], base: Backbone, precision: str) -> dict[str, Any]:
    first = next(iter(heads.values()))
    return {
        "count": len(heads),
        "precision": resolve_precision(precision),
        "weights": "RANDOM (timing only)",
        "layers": f"{first.feature_dim} -> {first.mlp.fc1.out_features} -> 1 per patch",
        "gflop_per_head": head_flops(first, base.grid_shape) / 1e9,
    }


def _warm_up(
    variants: Sequence[Variant],
    pipelines: dict[str, Pipeline],
    source: SyntheticFrameSource,
    opts: BenchOptions,
) -> None:
    if opts.warmup <= 0:  # max_frames=0 would mean "all": an endless synthetic stream
        return
    for v in variants:
        _run(pipelines[v.label], v, source, opts, opts.warmup * opts.batch)


def _run(
    pipe: Pipeline, v: Variant, source: SyntheticFrameSource, opts: BenchOptions, frames: int
) -> tuple[float, dict[str, dict[str, float]], int]:
    _set_threads(v.threads)
    pipe.timer = StageTimer()
    summary = pipe.run(
        source, batch_size=opts.batch, max_frames=frames, prefetch=v.prefetch, overlap=v.overlap
    )
    return summary.frames_s, summary.stages_ms, summary.frames


def time_rounds(
    variants: Sequence[Variant],
    pipelines: dict[str, Pipeline],
    source: SyntheticFrameSource,
    opts: BenchOptions,
) -> tuple[dict[str, list[dict[str, float]]], dict[int, list[float]]]:
    """``repeats`` rounds; each times the matmul per thread count, then every variant."""
    rounds: dict[str, list[dict[str, float]]] = {v.label: [] for v in variants}
    matmul: dict[int, list[float]] = {t: [] for t in opts.threads}
    steps = _progress(opts, opts.repeats * len(variants))
    for r in range(opts.repeats):
        for t in opts.threads:
            _set_threads(t)
            matmul[t].append(matmul_gflops(opts.matmul_size))
        k = r % len(variants)
        for v in [*variants[k:], *variants[:k]]:
            wall_s, stages, frames = _run(pipelines[v.label], v, source, opts, opts.frames)
            per_frame = {s: st["total"] / frames for s, st in stages.items()}
            rounds[v.label].append(per_frame | {"frame": wall_s * 1e3 / frames})
            steps.update(1)
    steps.close()
    return rounds, matmul


def _head_costs(
    heads: dict[str, MLPHead],
    base: Backbone,
    source: SyntheticFrameSource,
    projector: GroundProjector,
    opts: BenchOptions,
) -> dict[int, dict[str, Any]]:
    features = base.extract(source.images[:1]).features
    costs = {}
    for t in opts.threads:
        _set_threads(t)
        costs[t] = head_costs(dict(heads), features, projector, opts.head_precision)
    return costs


def _progress(opts: BenchOptions, total: int) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc="flint bench", unit="run", disable=not opts.progress)
