"""The ``stego`` label strategy: feature clusters labelled by their overlap with the corridor.

:meth:`StegoStrategy.fit` learns an embedding of the frozen backbone's patch features (a STEGO
head, or none for plain k-means) and a k-means cluster probe in it over a sample of the
dataset; :meth:`StegoStrategy.label` then clusters every patch of a frame and labels whole
clusters (see :mod:`flint_stego.propagate`), so the driven corridor spreads over every patch
of the surface it drove on.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from flint.core.corridor import above_horizon
from flint.core.errors import ConfigError, FrameError
from flint.core.interfaces import LabelSample, LabelStrategy
from flint.core.threads import torch_threads
from flint.core.types import Frame, PatchLabels
from flint_stego.config import StegoConfig, fingerprint, read_fingerprint
from flint_stego.embedding import EMBEDDINGS, Embedding
from flint_stego.kmeans import spherical_kmeans
from flint_stego.propagate import patch_share, propagate


class StegoStrategy(LabelStrategy):
    """Clusters of the frozen features (STEGO codes or the features themselves) that the wheels
    drove on are positive, the sky's clusters negative, the rest abstains."""

    name = "stego"
    Config = StegoConfig
    needs_features = True
    fits = True

    def __init__(self, config: StegoConfig | None = None) -> None:
        super().__init__(config)
        self.config: StegoConfig
        self.embedding: Embedding = EMBEDDINGS[self.config.method](self.config)
        self.centroids: torch.Tensor | None = None
        self._scores: Callable[[torch.Tensor], torch.Tensor] | None = None
        """The embedding's scorer against the centroids (:meth:`Embedding.scorer`)."""
        self.feature_dim: int | None = None
        self._horizon: dict[tuple[bytes, int, int, bytes, tuple[int, int]], np.ndarray] = {}
        self._hood: tuple[np.ndarray, tuple[int, int], np.ndarray] | None = None

    def fit(self, features: torch.Tensor) -> None:
        """Learn the embedding and the ``clusters`` centroids from ``(N, D, h, w)`` features;
        the same sample and ``seed`` give the same state, in any process: the fit runs on one
        torch thread (float sums in another order would give other weights; the small head
        trains as fast on one thread, and far faster when another process takes a core), the
        next step's teacher on a second one where torch may use two threads now (``threads``,
        or what the thread governor leaves) and there are two CPUs (same bits either way,
        :func:`~flint_stego.head.train_head`)."""
        threads = torch.get_num_threads()
        with torch_threads(1):
            self._fit(features, threads)

    def _fit(self, features: torch.Tensor, threads: int) -> None:
        features = _check_sample(features)
        generator = torch.Generator().manual_seed(self.config.seed)
        if len(features) > self.config.fit_frames:
            keep = torch.randperm(len(features), generator=generator)[: self.config.fit_frames]
            features = features[keep.sort().values]
        self.embedding.fit(features, generator, threads)
        points = self.embedding.embed(_sample_patches(features, self.config, generator))
        if len(points) < self.config.clusters:
            raise ConfigError(
                f"strategy stego: {len(points)} patches cannot make {self.config.clusters} "
                "clusters: fit on more frames or lower clusters"
            )
        self.centroids = spherical_kmeans(
            points, self.config.clusters, generator, iterations=self.config.kmeans_iterations
        )
        self._scores = self.embedding.scorer(self.centroids)
        self.feature_dim = int(features.shape[1])

    def state(self) -> dict[str, torch.Tensor]:
        """The embedding's tensors, the centroids and a fingerprint of the fit options."""
        if self.centroids is None or self.feature_dim is None:
            return {}
        return {
            **self.embedding.state(),
            "centroids": self.centroids.clone(),
            "fingerprint": fingerprint(self.config, self.feature_dim),
        }

    def load_state(self, state: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`state`; refuses one fitted with other fit options."""
        if "fingerprint" not in state or "centroids" not in state:
            raise ConfigError(
                f"not a stego strategy state (keys: {sorted(state)}): fit the strategy first"
            )
        saved = read_fingerprint(state["fingerprint"])
        feature_dim = int(saved.pop("feature_dim"))
        ours = self.config.fit_options()
        differ = sorted(k for k in set(saved) | set(ours) if saved.get(k) != ours.get(k))
        if differ:
            was = ", ".join(f"{k}={saved.get(k)!r}" for k in differ)
            now = ", ".join(f"{k}={ours.get(k)!r}" for k in differ)
            raise ConfigError(
                f"the stego state was fitted with {was}, but this strategy has {now}: "
                "configure it as it was fitted or fit it again"
            )
        self.embedding.load_state(state, feature_dim)
        self.centroids = state["centroids"].float().clone()
        self._scores = self.embedding.scorer(self.centroids)
        self.feature_dim = feature_dim

    def clusters(self, features: torch.Tensor) -> np.ndarray:
        """(h, w) int64: the cluster of every patch of one frame's features ``(1, D, h, w)``."""
        if self._scores is None or self.feature_dim is None:
            raise ConfigError(
                "the stego strategy is not fitted: call fit() on a sample of the dataset's "
                "feature grids, or load_state() with a saved state"
            )
        if features.ndim != 4 or features.shape[0] != 1 or features.shape[1] != self.feature_dim:
            raise FrameError(
                f"stego clusters one frame's (1, {self.feature_dim}, h, w) features (the "
                f"dimension it was fitted on), got {tuple(features.shape)}"
            )
        _, d, h, w = features.shape
        points = features[0].reshape(d, h * w).T.float()  # a transposed view, no copy
        return self._scores(points).argmax(dim=1).reshape(h, w).numpy()

    def label(self, sample: LabelSample) -> PatchLabels:
        """1 on the clusters the corridor drove over, 0 on the sky's, -1 elsewhere."""
        if sample.features is None:
            raise FrameError("the stego strategy needs the frame's feature grid")
        grid = sample.grid_shape
        if sample.features.grid_shape != tuple(grid):
            raise FrameError(
                f"features are on a {sample.features.grid_shape} grid, labels on {grid}"
            )
        labels = propagate(
            self.clusters(sample.features.features[:1]),
            sample.corridor.patch_fraction(grid),
            self._horizon_share(sample.frame, grid),
            self._hood_share(sample.exclude, grid),
            self.config,
        )
        return PatchLabels(labels, self.name)

    def _horizon_share(self, frame: Frame, grid: tuple[int, int]) -> np.ndarray:
        """(h, w) share of each patch above the horizon; cached per camera and mounting."""
        cam = frame.camera
        mount = np.ascontiguousarray(frame.T_base_camera).tobytes()
        key = (cam.K.tobytes(), cam.width, cam.height, mount, grid)
        if key not in self._horizon:
            if len(self._horizon) >= 8:
                self._horizon.clear()
            self._horizon[key] = patch_share(above_horizon(cam, frame.T_base_camera), grid)
        return self._horizon[key]

    def _hood_share(self, exclude: np.ndarray | None, grid: tuple[int, int]) -> np.ndarray:
        """(h, w) share of each patch on the hood; cached for the run's (unchanging) mask."""
        if exclude is None:
            return np.zeros(grid, dtype=np.float32)
        if self._hood is None or self._hood[0] is not exclude or self._hood[1] != grid:
            self._hood = (exclude, grid, patch_share(exclude, grid))
        return self._hood[2]


def _check_sample(features: torch.Tensor) -> torch.Tensor:
    if not isinstance(features, torch.Tensor) or features.ndim != 4 or len(features) == 0:
        got = tuple(features.shape) if isinstance(features, torch.Tensor) else type(features)
        raise ConfigError(f"stego fits on a (N, D, h, w) sample of feature grids, got {got}")
    features = features.float()
    rows = features.reshape(-1, features.shape[-1])
    if not torch.isfinite(torch.ones(1, len(rows)) @ rows).all():  # NaN and inf survive a sum
        raise ConfigError("the stego fit sample holds NaN or infinite features")
    return features


def _sample_patches(
    features: torch.Tensor, config: StegoConfig, generator: torch.Generator
) -> torch.Tensor:
    """(M, D) features of at most ``cluster_samples`` random patches of the sample."""
    n, _, h, w = features.shape
    total = n * h * w
    if total <= config.cluster_samples:
        index = torch.arange(total)
    else:
        index = torch.randperm(total, generator=generator)[: config.cluster_samples].sort().values
    rows = features.permute(0, 2, 3, 1)  # a view: (N, h, w, D)
    frame, patch = index // (h * w), index % (h * w)
    return rows[frame, patch // w, patch % w]
