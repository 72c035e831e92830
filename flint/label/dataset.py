"""Training patches from ``flint label`` output, read from the feature cache chunk by chunk.

A strategy's shards say which frames of which run were labelled and how; the cache holds those
frames' features. An epoch visits the runs of a split in chunks of frames (in a shuffled order),
takes up to ``max_patches`` labelled patches of each frame and shuffles them in a buffer of a
few chunks before cutting batches, so a dataset of hours never has to fit in memory.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors import safe_open

from flint.core.errors import ConfigError
from flint.label.cache import CACHE_FILE
from flint.label.store import read_json, read_metadata, read_tensors


@dataclass
class ShardRef:
    """One run's labels of the strategy."""

    run: str
    labels: torch.Tensor
    """(N, h, w) int8."""
    rows: np.ndarray
    """(N,) rows of the run's feature file."""


class LabelSet:
    """One strategy's labels over a ``flint label`` output folder."""

    def __init__(self, folder: str | Path, strategy: str) -> None:
        self.folder = Path(folder).expanduser()
        summary_path = self.folder / "summary.json"
        if not summary_path.is_file():
            raise ConfigError(
                f"{self.folder} is not a flint label output (no summary.json): run "
                f"flint label strategy={strategy} data=<logs> out={self.folder} first"
            )
        relabel = f"rerun flint label into {self.folder}"
        summary = read_json(summary_path, relabel)
        self.split: dict[str, list[str]] = read_json(self.folder / "split.json", relabel)
        self.cache = Path(summary["cache"])
        self.key = summary["backbone"]
        found = self.cache / CACHE_FILE
        if not found.is_file() or read_json(found, "relabel into a fresh cache=") != self.key:
            raise ConfigError(
                f"the labels in {self.folder} were made with features of {self.key['backbone_id']} "
                f"(input {self.key['input_size']}), and {self.cache} does not hold them (any more): "
                "relabel, or point the labels at their cache"
            )
        shard_dir = self.folder / "labels" / strategy
        if not shard_dir.is_dir():
            have = sorted(p.name for p in (self.folder / "labels").iterdir() if p.is_dir())
            raise ConfigError(
                f"{self.folder} has no labels of strategy {strategy!r} (it has: "
                f"{', '.join(have) or 'none'})"
            )
        self.strategy = strategy
        self.upper_bound = bool(summary["strategies"].get(strategy, {}).get("upper_bound", False))
        self.fingerprint = _fingerprint(shard_dir)
        self.shards = {
            p.stem: p for p in sorted(shard_dir.glob("*.safetensors")) if p.stem != "state"
        }

    @property
    def feature_dim(self) -> int:
        return int(self.key["feature_dim"])

    @property
    def backbone_id(self) -> str:
        return str(self.key["backbone_id"])

    def runs(self, side: str) -> list[str]:
        """The runs of split ``side`` (train / val) that have labels; an empty side is an error."""
        runs = [r for r in self.split.get(side, []) if r in self.shards]
        if not runs:
            raise ConfigError(
                f"the {side} split of {self.folder} has no labelled run (split: {self.split}); "
                "label more runs, or change flint label's val_fraction"
            )
        return runs

    def shard(self, run: str) -> ShardRef:
        tensors, _ = read_tensors(self.shards[run])
        return ShardRef(run, tensors["labels"], tensors["rows"].numpy())

    def patches(
        self, run: str, max_patches: int, rng: np.random.Generator, chunk: int = 32
    ) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        """(features (n, D) float32, labels (n,)) of up to ``max_patches`` labelled patches per
        frame, ``chunk`` frames at a time, read from the run's feature file."""
        ref = self.shard(run)
        with safe_open(str(self.cache / f"{run}.safetensors"), framework="pt") as f:
            sliced = f.get_slice("features")
            for start in range(0, len(ref.rows), chunk):
                rows = ref.rows[start : start + chunk]
                lo, hi = int(rows.min()), int(rows.max()) + 1
                feats = sliced[lo:hi][torch.from_numpy(rows - lo)]  # (c, D, h, w) float16
                yield _pick(feats, ref.labels[start : start + chunk], max_patches, rng)


def _pick(
    feats: torch.Tensor, labels: torch.Tensor, max_patches: int, rng: np.random.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """Up to ``max_patches`` labelled patches of each frame, drawn at random (all when 0)."""
    c, d = feats.shape[:2]
    flat_labels = labels.reshape(c, -1).numpy()
    keys = rng.random(flat_labels.shape)
    keys[flat_labels < 0] = np.inf  # abstaining patches are never drawn
    take = flat_labels.shape[1] if not max_patches else min(max_patches, flat_labels.shape[1])
    order = np.argsort(keys, axis=1)[:, :take]
    chosen = np.take_along_axis(keys, order, axis=1) < np.inf
    frame, patch = np.nonzero(chosen)
    patch = order[frame, patch]
    x = feats.reshape(c, d, -1)[torch.from_numpy(frame), :, torch.from_numpy(patch)]
    return x.float(), torch.from_numpy(flat_labels[frame, patch]).long()


def _fingerprint(shard_dir: Path) -> str:
    """The shards' own fingerprints, joined: what a head's labels were."""
    prints = []
    for p in sorted(shard_dir.glob("*.safetensors")):
        meta = read_metadata(p) or {}
        prints.append(f"{p.stem}:{meta.get('fingerprint', '')[:12]}")
    return ",".join(prints)
