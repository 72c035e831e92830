"""``flint hltm fit``: train the human-labelled baseline head on per-pixel labels in a bag.

Human-annotated logs (or the simulator's ``/gt/traversable``, its stand-in here) carry a label
image per camera frame; each frame's backbone features and its mask, brought onto the patch
grid, give training patches. The last ``val_fraction`` of the frames (by time) is held out.
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from flint.assemble import apply_process_options, build_plugin, top_level_options
from flint.core.command import Command
from flint.core.errors import ConfigError
from flint.core.heads import TraversabilityMLP
from flint.core.interfaces import Backbone, FrameSource
from flint.core.labels import mask_to_patch_labels
from flint.core.training import TrainConfig, auroc, fit_mlp
from flint.io.checkpoint import HeadMetadata, file_fingerprint, save_head

log = logging.getLogger(__name__)
LABEL = "label"


@dataclass
class PatchLabelOptions:
    """How a per-pixel label image becomes patch labels."""

    positive: int = 1
    """Label value of traversable pixels (the simulator's /gt/traversable: 1)."""
    negative: int = 0
    """Label value of non-traversable pixels; any other value (sky, robot, 255) abstains."""
    min_agreement: float = 0.75
    """A patch takes a label only when this fraction of its pixels agree."""


@dataclass
class HltmFitOptions:
    """The top-level options of ``flint hltm fit`` (source and backbone are their own groups)."""

    labels: PatchLabelOptions = field(default_factory=PatchLabelOptions)
    """Label values in the ground-truth image."""
    val_fraction: float = 0.15
    """Fraction of the frames (the last ones, by time) held out for validation."""
    train: TrainConfig = field(default_factory=TrainConfig)
    """Optimiser settings (the paper's defaults)."""
    out: str = "heads/hltm.safetensors"
    """Where the head checkpoint is written."""
    threads: int = 0
    """torch intra-op threads (0 = torch's default)."""
    progress: bool = True
    """Show progress bars."""


def patch_dataset(
    source: FrameSource, backbone: Backbone, labels_cfg: PatchLabelOptions, progress: bool
) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Per frame: (features (n, D), labels (n,)) of its non-abstaining patches (subsample with
    the source's own option, e.g. ``source.every``, so skipped frames are never decoded)."""
    out = []
    frames = tqdm(source.frames(), desc="features", unit="frame", disable=not progress)
    for frame in frames:
        if LABEL not in frame.ground_truth:
            raise ConfigError(
                f"frames carry no '{LABEL}' ground truth: set source.ground_truth_topics.{LABEL}"
            )
        grid = backbone.extract([frame.image]).features[0]  # (D, h, w)
        lab = mask_to_patch_labels(
            frame.ground_truth[LABEL],
            backbone.grid_shape,
            positive=labels_cfg.positive,
            negative=labels_cfg.negative,
            min_agreement=labels_cfg.min_agreement,
        )
        keep = torch.from_numpy(lab >= 0)
        out.append((grid.permute(1, 2, 0)[keep], torch.from_numpy(lab)[keep].long()))
    return out


def evaluate(mlp: TraversabilityMLP, feats: torch.Tensor, labels: torch.Tensor) -> dict[str, float]:
    """Patch accuracy at p = 0.5 and AUROC on held-out patches."""
    with torch.no_grad():
        logits = mlp(feats.T[None, :, :, None])[0, :, 0].numpy()
    y = labels.numpy()
    return {
        "patches": float(len(y)),
        "accuracy": float(((logits > 0) == (y == 1)).mean()),
        "auroc": auroc(logits, y),
    }


class HltmFit(Command):
    """Fit the HLTM baseline head on a labelled bag and write its safetensors checkpoint."""

    name = "hltm fit"
    help = "train the human-labelled baseline head on per-pixel labels recorded in a bag"
    config_name = "hltm_fit"
    options = HltmFitOptions

    def run(self, cfg: Any) -> int:
        opts: HltmFitOptions = top_level_options(HltmFitOptions, cfg)
        apply_process_options("INFO", opts.threads)
        backbone = build_plugin(self.registry, "backbone", cfg.backbone)
        source = build_plugin(self.registry, "source", cfg.source)
        per_frame = patch_dataset(source, backbone, opts.labels, opts.progress)
        n_val = round(len(per_frame) * opts.val_fraction)
        if len(per_frame) - n_val < 1:
            raise ConfigError(f"only {len(per_frame)} labelled frames: record a longer log")
        train, val = per_frame[: len(per_frame) - n_val], per_frame[len(per_frame) - n_val :]
        x, y = _stack(train)
        print(
            f"training on {len(x)} patches from {len(train)} frames ({float(y.float().mean()):.0%} traversable)"
        )
        train_opts = asdict(opts.train)
        mlp = _fit(x, y, opts.train, opts.progress)
        metrics = evaluate(mlp, *_stack(val)) if val else {}
        meta = HeadMetadata(
            backbone.backbone_id,
            backbone.feature_dim,
            "hltm",
            training={**train_opts, "frames": len(train), "patches": len(x), "val": metrics},
            dataset_fingerprint=_fingerprint(Path(cfg.source.path)),
        )
        path = save_head(opts.out, mlp, meta)
        print(f"held-out: {json.dumps(metrics)}")
        print(f"wrote {path}")
        return 0


def _stack(frames: list[tuple[torch.Tensor, torch.Tensor]]) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.cat([f for f, _ in frames]), torch.cat([lab for _, lab in frames])


def _fit(
    x: torch.Tensor, y: torch.Tensor, config: TrainConfig, progress: bool
) -> TraversabilityMLP:
    bar = tqdm(total=config.epochs, desc="epochs", disable=not progress)

    def on_epoch(epoch: int, loss: float) -> None:
        bar.update(1)
        bar.set_postfix(loss=f"{loss:.4f}")

    try:
        return fit_mlp(x, y, config, on_epoch=on_epoch)
    finally:
        bar.close()


def _fingerprint(path: Path) -> str:
    files = sorted(path.glob("*.mcap")) + sorted(path.glob("*.db3")) if path.is_dir() else [path]
    return ",".join(file_fingerprint(f)[:16] for f in files) if files else ""
