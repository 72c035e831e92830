"""Synthetic scenes with planted structure: four "materials" laid out under a real camera.

Every frame of a forward camera (256 x 256 px on a 32 x 32 patch grid) shows sky above the
horizon, a road of varying width and position below it, grass beside the road and bushes on
the grass. A material's patch features are its prototype plus noise (and a per-frame lighting
offset); the corridor is a strip on the near road, the hood covers the bottom two patch rows.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import pytest
import torch

from flint.core.corridor import Corridor, above_horizon
from flint.core.interfaces import LabelSample
from flint.core.threads import torch_threads
from flint.core.types import FeatureGrid
from flint.testing import make_frame

SIZE = 256
GRID = (32, 32)
PATCH = SIZE // GRID[0]
MATERIALS = ("sky", "road", "grass", "bush")
SKY, ROAD, GRASS, BUSH = range(4)
HOOD_ROWS = 2


@dataclass
class Scene:
    """N frames: features (N, D, 32, 32), materials (N, 32, 32) and each frame's sample; the
    first ``fit_frames`` are the fit sample, the rest are labelled unseen."""

    features: torch.Tensor
    materials: np.ndarray
    samples: list[LabelSample]
    fit_frames: int
    grid: tuple[int, int] = GRID

    @property
    def fit_sample(self) -> torch.Tensor:
        return self.features[: self.fit_frames]

    def unseen(self) -> list[int]:
        return list(range(self.fit_frames, len(self.samples)))

    def where(self, i: int, material: str) -> np.ndarray:
        """(32, 32) bool: frame i's patches of a material, off the hood."""
        return (self.materials[i] == MATERIALS.index(material)) & ~self.hood()

    def hood(self) -> np.ndarray:
        """(32, 32) bool: the hood's patches."""
        rows = np.arange(GRID[0])[:, None] >= GRID[0] - HOOD_ROWS
        return np.broadcast_to(rows, GRID)

    def corridor_patches(self, i: int) -> np.ndarray:
        """(32, 32) bool: patches the corridor touches."""
        return self.samples[i].corridor.patch_fraction(GRID) > 0


@functools.cache
def horizon_rows() -> int:
    """Patch rows whose patches lie mostly above the camera's horizon."""
    frame = make_frame(width=SIZE, height=SIZE)
    share = above_horizon(frame.camera, frame.T_base_camera).reshape(GRID[0], PATCH, -1)
    return int((share.mean(axis=(1, 2)) > 0.5).sum())


def layout(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(materials (32, 32), corridor pixel mask (256, 256)) of one random frame."""
    top = horizon_rows()
    mats = np.full(GRID, GRASS)
    mats[:top] = SKY
    centre, half = rng.integers(11, 21), rng.integers(4, 8)
    mats[top:, centre - half : centre + half] = ROAD
    for _ in range(2):  # beside the road: the road spans columns 4..27 at most
        r = rng.integers(top, GRID[0] - 6)
        c = rng.integers(0, 2) if rng.random() < 0.5 else rng.integers(28, 30)
        mats[r : r + 4, c : c + 3] = BUSH
    corridor = np.zeros((SIZE, SIZE), dtype=bool)
    corridor[20 * PATCH :, (centre - 1) * PATCH : (centre + 1) * PATCH] = True
    return mats, corridor


def make_scene(
    n: int, fit_frames: int, *, dim: int = 64, noise: float = 0.6, seed: int = 0
) -> Scene:
    """``n`` random frames of the four materials with ``dim``-dimensional features."""
    rng = np.random.default_rng(seed)
    protos = rng.normal(size=(4, dim)).astype(np.float32)
    hood = np.zeros((SIZE, SIZE), dtype=bool)
    hood[(GRID[0] - HOOD_ROWS) * PATCH :] = True
    features = torch.empty(n, dim, *GRID)
    mats, samples = [], []
    for i in range(n):
        m, corridor = layout(rng)
        light = 0.3 * rng.normal(size=dim).astype(np.float32)
        noisy = rng.standard_normal(size=(*GRID, dim), dtype=np.float32) * noise
        features[i] = torch.from_numpy(protos[m] + light + noisy).permute(2, 0, 1)
        frame = make_frame(i, width=SIZE, height=SIZE, T_odom_base=np.eye(4))
        sample = LabelSample(
            frame,
            GRID,
            features=FeatureGrid(features[i : i + 1], "synthetic"),
            exclude=hood,
            _corridor=Corridor(corridor, np.zeros((0, 2, 3))),
        )
        mats.append(m)
        samples.append(sample)
    return Scene(features, np.stack(mats), samples, fit_frames)


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread() -> Iterator[None]:
    """These tests' tensors are small: on shared cores a second torch thread mostly waits for
    the first. The timing test sets its own thread count."""
    with torch_threads(1):
        yield


@pytest.fixture(scope="session")
def scene() -> Scene:
    """48 frames: 40 to fit on, 8 unseen to label."""
    return make_scene(48, 40)


@pytest.fixture(scope="session")
def scene_maker() -> Callable[..., Scene]:
    """:func:`make_scene`, for tests that need their own scene."""
    return make_scene
