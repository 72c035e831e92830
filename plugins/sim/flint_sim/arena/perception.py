"""What the arena's robot sees: a trained head's costmap, or one of the two bounds.

- a head: the backbone and the head through FLINT's :class:`~flint.core.pipeline.Pipeline`,
  exactly as ``flint run`` computes it (IPM onto the odom grid);
- ``ground_truth`` (upper bound): the cells the camera sees, filled from the world's ground truth
  (0 drivable, 100 not): the costmap of a perfect head, with the same field of view;
- ``constant`` (lower bound): every cell in view at cost 50, a head that knows nothing.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from flint.core.interfaces import Backbone, Head
from flint.core.ipm import GridSpec, GroundProjector
from flint.core.pipeline import Pipeline
from flint.core.types import Costmap, Frame
from flint_sim.arena.truth import WorldTruth

GROUND_TRUTH, CONSTANT = "ground_truth", "constant"
BOUNDS = {GROUND_TRUTH: "upper bound", CONSTANT: "lower bound"}


class Perception(ABC):
    """One frame in, one odom costmap out."""

    role = "head"

    def __init__(self, name: str, grid: GridSpec) -> None:
        self.name, self.grid = name, grid

    @abstractmethod
    def costmap(self, frame: Frame) -> Costmap:
        """The frame's costmap in the odom frame (``frame.T_odom_base`` places it)."""

    def bind(self, truth: WorldTruth) -> None:  # noqa: B027 (a hook most perceptions skip)
        """Called with the world's ground truth before a run (only the upper bound reads it)."""


class HeadPerception(Perception):
    """A trained head on the backbone's features, as ``flint run`` runs it."""

    def __init__(
        self, name: str, backbone: Backbone, head: Head, grid: GridSpec, head_precision: str
    ) -> None:
        super().__init__(name, grid)
        self.pipeline = Pipeline(backbone, {name: head}, grid, head_precision=head_precision)

    def costmap(self, frame: Frame) -> Costmap:
        return self.pipeline.process([frame])[0].costmaps[self.name]


class _InView(Perception):
    """A constant probability over the patches, projected like a head's."""

    value = 0.5

    def __init__(self, name: str, grid: GridSpec, grid_shape: tuple[int, int]) -> None:
        super().__init__(name, grid)
        self.grid_shape = grid_shape
        self._projector: GroundProjector | None = None
        self._probabilities = np.full(grid_shape, self.value, dtype=np.float32)

    def _projected(self, frame: Frame) -> Costmap:
        p = self._projector
        if p is None or not p.matches(frame.camera, frame.T_base_camera, self.grid_shape):
            p = self._projector = GroundProjector(
                self.grid, frame.camera, frame.T_base_camera, self.grid_shape
            )
        return p.project(self._probabilities, frame.stamp_ns, frame.T_odom_base)

    def costmap(self, frame: Frame) -> Costmap:
        return self._projected(frame)


class ConstantPerception(_InView):
    role = BOUNDS[CONSTANT]


class GroundTruthPerception(_InView):
    role = BOUNDS[GROUND_TRUTH]
    value = 1.0

    truth: WorldTruth | None = None

    def bind(self, truth: WorldTruth) -> None:
        self.truth = truth

    def costmap(self, frame: Frame) -> Costmap:
        assert self.truth is not None, "bind() the world's ground truth first"
        return self.truth.costmap_like(self._projected(frame))
