"""Options of ``flint bench``: what to compare in one run, and how long to measure."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from omegaconf import DictConfig, OmegaConf

from flint.assemble import build_config_for
from flint.core.errors import ConfigError, require_options
from flint.io.outputs import check_writable
from flint.plugins.backbones.runtime import get_runtime

RANDOM_WEIGHTS = "random"
"""``backbone.weights=random``: a randomly initialised model, for timing without the weights."""


@dataclass
class BenchOptions:
    """Options of ``flint bench`` (lists are compared against each other in one run)."""

    runtime: list[str] = field(default_factory=lambda: ["auto"])
    """Backbone runtimes to compare (flint.plugins.backbones.runtime; auto = what flint run
    picks on this CPU; the dev-only peer optimum_openvino); the first is the baseline of the
    ratios. eager is the plain Hugging Face transformers forward for DINOv3."""
    threads: list[int] = field(default_factory=lambda: [0])
    """Intra-op thread counts to compare; 0 = auto, as flint run: the CPUs this process may
    use, fewer while other processes keep some busy."""
    load: list[int] = field(default_factory=lambda: [0])
    """Competing busy processes (one core each) while a variant is timed, to compare:
    load=[0,1] shows what another process taking a core costs each variant."""
    real_frames: list[str] = field(default_factory=list)
    """Real camera frames: bags (flint sim record), image folders, or skimage (the photos the
    EfficientNet test uses). Half calibrate the int8 runtimes, the other half check every
    runtime's cosine; empty = synthetic frames (timing only)."""
    prefetch: list[int] = field(default_factory=lambda: [0])
    """Frames decoded ahead on a second thread (0 = none), to compare."""
    overlap: list[bool] = field(default_factory=lambda: [False])
    """Heads, IPM and sinks on a second thread while the backbone encodes the next frame."""
    heads: int = 4
    """Random MLP heads (D -> 512 -> 1) on the shared backbone pass; timing only."""
    head_precision: str = "auto"
    """Precision of the fused heads, as ``flint run head_precision=`` (fp32, bf16, int8, auto)."""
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
        from flint.bench.peers import PEERS

        for name in self.runtime:
            if name not in PEERS:
                get_runtime(name)
        if any(n < 0 for n in self.load) or any(t < 0 for t in self.threads):
            raise ConfigError(
                f"flint bench needs load >= 0 and threads >= 0 (0 = auto); got "
                f"load={self.load}, threads={self.threads}"
            )
        positive = {"repeats": self.repeats, "frames": self.frames, "batch": self.batch}
        bad = [f"{k}={v}" for k, v in positive.items() if v < 1]
        if bad or self.heads < 1 or len(self.resolution) > 2:
            raise ConfigError(
                f"flint bench needs repeats, frames, batch and heads >= 1 and resolution [H, W] "
                f"or [S]; got {', '.join(bad) or f'heads={self.heads}, resolution={self.resolution}'}"
            )
        require_options(
            "flint bench",
            (
                all(n >= 0 for n in self.prefetch),
                f"prefetch must be 0 or more, got {self.prefetch}",
            ),
            (self.warmup >= 0, f"warmup must be 0 or more, got {self.warmup}"),
            (self.matmul_size >= 16, f"matmul_size must be 16 or more, got {self.matmul_size}"),
            (self.cosine_frames >= 1, f"cosine_frames must be 1 or more, got {self.cosine_frames}"),
        )
        if self.out:
            check_writable(self.out, "out", folder=False)  # before the run, not after it


def _is_list(annotation: Any) -> bool:
    return str(annotation).startswith("list")
