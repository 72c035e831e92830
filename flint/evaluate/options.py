"""The options of ``flint eval zero-shot`` and ``flint eval driven-cost`` (shared by the commands
and by the tasks that run their work, here or on a cluster)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from flint.io.rellis3d import RELLIS_IDS, RELLIS_TRAVERSABLE


def _default_collapse() -> dict[str, int]:
    names = {v: k for k, v in RELLIS_IDS.items()}
    return {names[i]: t for i, t in RELLIS_TRAVERSABLE.items()}


@dataclass
class ZeroShotOptions:
    """The options of ``flint eval zero-shot``."""

    heads: list[str] = field(default_factory=list)
    """Heads: names ($FLINT_HEADS/<name>.safetensors) or checkpoint paths."""
    data: str = ""
    """A RELLIS-3D tree (the real dataset, or a simulator biome exported with flint sim record
    rellis_out=...)."""
    split: str = ""
    """A RELLIS-3D split list (test, val …); "" = every labelled image."""
    out: str = "eval"
    """Output folder: eval.json, curves and overlays."""
    collapse: dict[str, int] = field(default_factory=_default_collapse)
    """RELLIS-3D class -> 1 traversable / 0 not / 255 ignored. The paper does not list its
    collapse; this is FLINT's for a Husky (dirt, grass, asphalt, concrete drivable; void and
    sky ignored; everything else not). Mud and puddle are also reported flipped."""
    threshold: float = 0.5
    """The probability above which a pixel counts as traversable for IoU."""
    pixels_per_frame: int = 20000
    """Pixels kept per frame (a fixed seeded sample, the same for every head; 0 = all)."""
    max_frames: int = 0
    """Stop after this many images (0 = all)."""
    overlays: int = 4
    """Frames drawn in the overlay sheet."""
    audit: str = ""
    """A flint sim audit report (audit.json) whose difficulty baselines are shown beside."""
    seed: int = 0
    """Seed of the pixel sample."""
    threads: int = 0
    """torch intra-op threads (0 = torch's default)."""
    progress: bool = True
    """Show a progress bar."""
    log_level: str = "INFO"
    """Python logging level."""


@dataclass
class DrivenCostOptions:
    """The options of ``flint eval driven-cost``."""

    heads: list[str] = field(default_factory=list)
    """Heads: names ($FLINT_HEADS/<name>.safetensors) or checkpoint paths."""
    data: Any = None
    """Logs: a folder of logs or a list of log paths (read with the configured source)."""
    out: str = "eval"
    """Output folder (eval.json)."""
    horizon_s: float = 4.0
    """Seconds of driving after each frame that make its driven path (the paper does not state
    it; 4 s is 4-8 m at trail speeds, inside the 12 m costmap)."""
    alternatives: int = 100
    """Random kinematically feasible paths per frame (the paper: 100)."""
    every: int = 5
    """Evaluate every n-th frame (neighbouring frames see almost the same path)."""
    max_frames: int = 0
    """Frames evaluated per log at most (0 = all)."""
    reference: str = ""
    """The head others are compared with per log ("" = the first)."""
    baselines: list[str] = field(default_factory=lambda: ["random", "ground_truth"])
    """Costmaps scored beside the heads: random (about 50 by construction) and ground_truth
    (the log's /gt/traversable on the patch grid: an upper bound), where the log has it."""
    tie_weight: float = 0.5
    """Weight of an alternative as costly as the driven path (0.5: mid-rank, so a costmap that
    cannot tell paths apart scores 50; 1.0: the paper's c_i <= c_driven)."""
    seed: int = 0
    """Seed of the alternatives and the random baseline."""
    threads: int = 0
    """torch intra-op threads (0 = torch's default)."""
    progress: bool = True
    """Show a progress bar."""
    log_level: str = "INFO"
    """Python logging level."""
