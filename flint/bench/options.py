"""Options of ``flint bench``: what to compare in one run, and how long to measure."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from omegaconf import DictConfig, OmegaConf

from flint.assemble import build_config_for
from flint.core.errors import ConfigError
from flint.plugins.backbones.runtime import get_runtime

RANDOM_WEIGHTS = "random"
"""``backbone.weights=random``: a randomly initialised model, for timing without the weights."""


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
        opts = {k: v for k, v in raw.items() if not isinstance(v, dict)}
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
