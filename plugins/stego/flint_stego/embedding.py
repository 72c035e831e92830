"""Where the cluster probe works: one unit vector per patch, from STEGO codes or raw features.

The ``method`` option picks an :class:`Embedding` from :data:`EMBEDDINGS`; the strategy fits
k-means on whatever vectors it returns, so both methods share the probe and the labelling.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import torch
import torch.nn.functional as F

from flint.core.errors import ConfigError
from flint_stego.config import StegoConfig
from flint_stego.head import FoldedHead, SegmentationHead, new_head, train_head


class Embedding(ABC):
    """Maps backbone features ``(M, D)`` of patches to unit vectors ``(M, C)``."""

    @abstractmethod
    def fit(self, features: torch.Tensor, generator: torch.Generator, threads: int = 1) -> None:
        """Learn from a sample of feature grids ``(N, D, h, w)`` on up to ``threads`` threads
        (the result is the same whatever the count)."""

    @abstractmethod
    def directions(self, points: torch.Tensor) -> torch.Tensor:
        """Vectors ``(M, C)`` of patch features ``(M, D)`` whose directions are the embedding
        (not normalised: cosine k-means assigns by direction alone)."""

    def scorer(self, centroids: torch.Tensor) -> Callable[[torch.Tensor], torch.Tensor]:
        """Scores ``(M, k)`` of patch features ``(M, D)`` against unit ``centroids`` ``(k, C)``
        (their dot products with :meth:`directions`): a patch's cluster is its best score."""
        return lambda points: self.directions(points) @ centroids.T

    def embed(self, points: torch.Tensor) -> torch.Tensor:
        """Unit vectors ``(M, C)`` of patch features ``(M, D)``."""
        return F.normalize(self.directions(points), dim=1)

    @abstractmethod
    def state(self) -> dict[str, torch.Tensor]:
        """What :meth:`fit` learnt."""

    @abstractmethod
    def load_state(self, state: dict[str, torch.Tensor], feature_dim: int) -> None:
        """Restore :meth:`state` for features of ``feature_dim``."""


class FeatureEmbedding(Embedding):
    """The L2-normalised backbone features themselves (the paper's plain k-means figure)."""

    def __init__(self, config: StegoConfig) -> None:
        self.config = config

    def fit(self, features: torch.Tensor, generator: torch.Generator, threads: int = 1) -> None:
        """Nothing to learn."""

    def directions(self, points: torch.Tensor) -> torch.Tensor:
        return points.float()

    def state(self) -> dict[str, torch.Tensor]:
        return {}

    def load_state(self, state: dict[str, torch.Tensor], feature_dim: int) -> None:
        """Nothing to restore."""


class StegoEmbedding(Embedding):
    """Unit codes of a STEGO segmentation head trained on the frozen features."""

    PREFIX = "head."

    def __init__(self, config: StegoConfig) -> None:
        self.config = config
        self.head: SegmentationHead | None = None
        self._folded: FoldedHead | None = None

    def fit(self, features: torch.Tensor, generator: torch.Generator, threads: int = 1) -> None:
        self._use(train_head(features, self.config, generator, threads=threads))

    def _use(self, head: SegmentationHead) -> None:
        self.head = head.eval()
        self._folded = head.fold()

    def directions(self, points: torch.Tensor) -> torch.Tensor:
        return self._trained()(points)

    def scorer(self, centroids: torch.Tensor) -> Callable[[torch.Tensor], torch.Tensor]:
        return self._trained().scoring(centroids)  # the centroids folded into the head

    def _trained(self) -> FoldedHead:
        if self._folded is None:
            raise ConfigError("the stego head is not trained: call fit() or load_state() first")
        return self._folded

    def state(self) -> dict[str, torch.Tensor]:
        if self.head is None:
            return {}
        return {self.PREFIX + k: v.detach().clone() for k, v in self.head.state_dict().items()}

    def load_state(self, state: dict[str, torch.Tensor], feature_dim: int) -> None:
        head = new_head(feature_dim, self.config)
        own = {
            k.removeprefix(self.PREFIX): v for k, v in state.items() if k.startswith(self.PREFIX)
        }
        try:
            head.load_state_dict(own, strict=True)
        except RuntimeError as exc:
            raise ConfigError(f"the saved stego head does not fit its options: {exc}") from exc
        self._use(head)


EMBEDDINGS: dict[str, type[StegoEmbedding] | type[FeatureEmbedding]] = {
    "stego": StegoEmbedding,
    "kmeans": FeatureEmbedding,
}
"""The embedding of each ``method``."""
