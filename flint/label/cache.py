"""The feature cache: every run's backbone features, extracted once and shared by every strategy
(and by ``flint train``).

One cache folder belongs to one backbone at one input size (its ``cache.json`` says which); a
folder made by another backbone is refused rather than mixed. Each run is one safetensors file,
``<run>.safetensors``: ``features`` (N, D, h, w) float16, ``stamps_ns`` (N,) int64, ``seq`` (N,)
int64 (the image's index in the log), written atomically once the run is complete.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from flint.core.corridor import above_horizon
from flint.core.errors import ConfigError
from flint.core.hood import fit_hood_mask
from flint.core.interfaces import Backbone, FrameSource
from flint.core.trajectory import Trajectory
from flint.core.types import Frame
from flint.executor.timeline import mark
from flint.label.runs import Run
from flint.label.store import (
    read_json,
    read_metadata,
    read_tensor,
    read_tensors,
    write_atomic,
    write_json_atomic,
)

CACHE_FILE = "cache.json"


def backbone_key(backbone: Backbone) -> dict[str, object]:
    """What identifies a backbone's features: its id, feature size and input size."""
    return {
        "backbone_id": backbone.backbone_id,
        "feature_dim": int(backbone.feature_dim),
        "input_size": list(backbone.input_size),
        "grid_shape": list(backbone.grid_shape),
    }


@dataclass
class RunFeatures:
    """One run's cached features."""

    features: torch.Tensor
    """(N, D, h, w) float16."""
    stamps_ns: np.ndarray
    """(N,) int64 image stamps."""
    seq: np.ndarray
    """(N,) int64 index of each image in the log."""
    hood: np.ndarray | None = None
    """(H, W) bool: the vehicle hood fitted on this run (None: not fitted or none seen)."""

    @property
    def grid_shape(self) -> tuple[int, int]:
        return int(self.features.shape[2]), int(self.features.shape[3])

    def index_of(self) -> dict[int, int]:
        """Stamp -> row."""
        return {int(s): i for i, s in enumerate(self.stamps_ns)}


class FeatureCache:
    """The cache folder of one backbone."""

    def __init__(self, root: str | Path, backbone: Backbone) -> None:
        self.root = Path(root).expanduser()
        self.key = backbone_key(backbone)
        meta_path = self.root / CACHE_FILE
        if meta_path.is_file():
            found = read_json(meta_path, "delete that cache folder or pass another cache=")
            if found != self.key:
                raise ConfigError(
                    f"the feature cache {self.root} holds features of {found.get('backbone_id')} "
                    f"({found.get('feature_dim')}-d, input {found.get('input_size')}), not of "
                    f"{self.key['backbone_id']} ({self.key['feature_dim']}-d, input "
                    f"{self.key['input_size']}): use another cache= folder, or the backbone "
                    "that made it"
                )
        else:
            write_json_atomic(meta_path, self.key)

    def path(self, run: Run) -> Path:
        return self.root / f"{run.name}.safetensors"

    def has(self, run: Run, source_fingerprint: str) -> bool:
        meta = read_metadata(self.path(run))
        return meta is not None and meta.get("source") == source_fingerprint

    def stamps(self, run: Run) -> np.ndarray:
        """(N,) int64 image stamps of a cached run, without reading its features."""
        return read_tensor(self.path(run), "stamps_ns").numpy()

    def load(self, run: Run) -> RunFeatures:
        tensors, _ = read_tensors(self.path(run))
        hood = tensors["hood"].numpy().astype(bool) if "hood" in tensors else None
        return RunFeatures(
            tensors["features"],
            tensors["stamps_ns"].numpy(),
            tensors["seq"].numpy(),
            hood if hood is not None and hood.any() else None,
        )

    def extract(
        self,
        run: Run,
        source: FrameSource,
        backbone: Backbone,
        source_fingerprint: str,
        *,
        batch_size: int = 8,
        progress: bool = True,
        total: int | None = None,
        hood: HoodOptions | None = None,
    ) -> int:
        """Extract and store one run's features (and its hood mask); returns the frame count."""
        feats: list[torch.Tensor] = []
        stamps: list[int] = []
        seqs: list[int] = []
        views = _HoodSample(hood.frames if hood else 0)
        bar = tqdm(desc=f"features {run.name}", unit="frame", total=total, disable=not progress)
        for batch in _batches(source.frames(), batch_size):
            if not stamps:
                mark(f"features {run.name}: first batch")
            grid = backbone.extract([f.image for f in batch]).features
            feats.append(grid.to(torch.float16))
            stamps += [f.stamp_ns for f in batch]
            seqs += [f.seq for f in batch]
            for f in batch:
                views.offer(f)
            bar.update(len(batch))
        bar.close()
        if not stamps:
            raise ConfigError(
                f"{run.path}: no usable frames (skipped: {dict(source.stats.skipped)})"
            )
        mask = views.fit(source.odometry(), hood) if hood else None
        tensors = {
            "features": torch.cat(feats),
            "stamps_ns": torch.tensor(stamps, dtype=torch.int64),
            "seq": torch.tensor(seqs, dtype=torch.int64),
        }
        if mask is not None and mask.any():
            tensors["hood"] = torch.from_numpy(mask.astype(np.uint8))
        write_atomic(
            self.path(run),
            tensors,
            {
                "source": source_fingerprint,
                "run": run.name,
                **{k: str(v) for k, v in self.key.items()},
            },
        )
        return len(stamps)


@dataclass
class HoodOptions:
    """Fitting the vehicle-hood mask of each run (:func:`flint.core.hood.fit_hood_mask`)."""

    enabled: bool = True
    """Fit one per run; false: no hood is excluded."""
    frames: int = 40
    """Pairs of frames a second apart (taken while moving, spread over the run) it is fitted on."""
    max_change: float = 5.0
    """Median change between a pair's frames (grey levels) up to which a pixel is static."""
    min_travel_m: float = 0.5
    """Only pairs between which the robot moved this far are used (a standing robot sees a
    static world)."""


class _HoodSample:
    """Pairs of frames ``gap_s`` apart, up to ``n`` spread over a run of unknown length (every
    k-th candidate; k doubles when the store is full)."""

    def __init__(self, n: int, gap_s: float = 1.0) -> None:
        self.n, self.gap_ns, self.stride, self.seen = n, round(gap_s * 1e9), 1, 0
        self.recent: deque[Frame] = deque()
        self.pairs: list[tuple[Frame, Frame]] = []

    def offer(self, frame: Frame) -> None:
        if not self.n:
            return
        self.recent.append(frame)
        old = None
        while self.recent and self.recent[0].stamp_ns <= frame.stamp_ns - self.gap_ns:
            old = self.recent.popleft()
        if old is None:
            return
        if self.seen % self.stride == 0:
            self.pairs.append((old, frame))
            if len(self.pairs) > 2 * self.n:
                self.pairs = self.pairs[::2]
                self.stride *= 2
        self.seen += 1

    def fit(self, odometry: Trajectory | None, options: HoodOptions) -> np.ndarray | None:
        if not options.enabled or len(self.pairs) < 3:
            return None
        pairs = self.pairs
        if odometry is not None and len(odometry) > 1:
            xy, stamps = odometry.positions()[:, :2], odometry.stamps_ns

            def at(stamp: int) -> np.ndarray:
                return xy[min(int(np.searchsorted(stamps, stamp)), len(xy) - 1)]

            pairs = [
                (a, b)
                for a, b in pairs
                if np.linalg.norm(at(b.stamp_ns) - at(a.stamp_ns)) >= options.min_travel_m
            ]
        pairs = pairs[:: max(1, len(pairs) // options.frames)][: options.frames]
        if len(pairs) < 3:
            return None
        last = pairs[-1][1]
        ground = ~above_horizon(last.camera, last.T_base_camera)
        shape = last.image.shape
        images = [(a.image, b.image) for a, b in pairs if a.image.shape == b.image.shape == shape]
        return fit_hood_mask(images, ground, max_change=options.max_change)


def _batches(frames: Iterator[Frame], size: int) -> Iterator[list[Frame]]:
    batch: list[Frame] = []
    for frame in frames:
        batch.append(frame)
        if len(batch) == size:
            yield batch
            batch = []
    if batch:
        yield batch
