"""Small worlds and cameras so the simulator tests stay fast on two shared cores."""

from __future__ import annotations

from typing import Any

import pytest

from flint_sim.config import CameraConfig, RecordConfig, WorldConfig, load_biome

#: A compact world: small texture, few obstacles, a short loop.
SMALL_WORLD: dict[str, Any] = {
    "size_m": 70.0,
    "terrain_cells": 64,
    "texture_px": 512,
    "trees": 40,
    "bushes": 30,
    "rocks": 12,
    "logs": 6,
    "puddles": 6,
    "mud_patches": 6,
    "rubble_patches": 6,
    "tall_grass_patches": 12,
    "obstacle_band_m": 15.0,
    "trail": {"radius_m": 20.0},
}


def small_world(biome: str = "forest", **overrides: Any) -> WorldConfig:
    return load_biome(biome, {**SMALL_WORLD, **overrides})


@pytest.fixture
def world() -> WorldConfig:
    return small_world()


@pytest.fixture(scope="session")
def world_factory() -> Any:
    return small_world


@pytest.fixture
def camera() -> CameraConfig:
    """A 160 x 85 camera (the default's aspect), fast to render."""
    return CameraConfig(width=160, height=85)


@pytest.fixture
def record_config(tmp_path: Any, world: WorldConfig, camera: CameraConfig) -> RecordConfig:
    return RecordConfig(out=str(tmp_path / "bag"), seed=3, duration=2.0, world=world, camera=camera)
