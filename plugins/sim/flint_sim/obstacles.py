"""Where obstacles stand and what they look like: trees, bushes, rocks and logs.

Placement is pure numpy on the layout, so it is seeded and testable without pybullet. Obstacles
are kept off the trail and its verge (the demonstrator never needs to dodge them) and cluster
within ``obstacle_band_m`` of the trail, where the camera sees them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flint_sim.config import WorldConfig
from flint_sim.meshes import Mesh, blob, cylinder, merge, rotation_y
from flint_sim.noise import draw
from flint_sim.ontology import C, by_name
from flint_sim.terrain import Layout


@dataclass
class Part:
    """One rendered piece of an obstacle: a mesh in the obstacle's frame and its look."""

    mesh: Mesh
    rgb: tuple[float, float, float]
    texture: str
    """Detail texture kind: "bark", "foliage" or "rock"."""
    collision: tuple[str, float, float] | None
    """(``"cylinder"``/``"sphere"``, radius, height) collision primitive, or None (canopies)."""
    offset_z: float = 0.0
    """Height of the collision primitive's centre above the obstacle's base."""


@dataclass
class Obstacle:
    """One obstacle instance: class, base position, heading and parts."""

    cls: int
    xy: np.ndarray
    yaw: float
    radius: float
    """Footprint radius used for spacing and trail clearance."""
    parts: list[Part]
    lying: bool = False
    """Logs lie along their heading (their collision cylinder is rotated onto the ground)."""


def _tint(rgb: list[int], jitter: float, rng: np.random.Generator) -> tuple[float, float, float]:
    scale = 1 + rng.uniform(-jitter, jitter) + rng.uniform(-jitter, jitter, 3) * 0.4
    r, g, b = np.clip(np.asarray(rgb) / 255.0 * scale, 0, 1)
    return float(r), float(g), float(b)


def _tree(cfg: WorldConfig, rng: np.random.Generator) -> tuple[list[Part], float]:
    pal = cfg.objects
    trunk_r, trunk_h = rng.uniform(0.12, 0.3), draw(rng, cfg.tree_trunk_m, "world.tree_trunk_m")
    trunk = Part(
        cylinder(trunk_r, trunk_h + 1.0, 7, trunk_r * 0.7),
        _tint(pal.trunk, pal.jitter, rng),
        "bark",
        ("cylinder", trunk_r, trunk_h + 1.0),
        (trunk_h + 1.0) / 2,
    )
    if rng.uniform() < cfg.conifer_fraction:
        width, tiers = rng.uniform(1.2, 2.2), int(rng.integers(3, 5))
        cones = [
            cylinder(width * (1 - 0.2 * k), 2.0, 9, 0.05).translated(
                [0, 0, trunk_h * 0.6 + 1.3 * k]
            )
            for k in range(tiers)
        ]
        canopy = Part(merge(cones), _tint(pal.conifer, pal.jitter, rng), "foliage", None)
        return [trunk, canopy], trunk_r
    radii = (rng.uniform(1.4, 2.8), rng.uniform(1.4, 2.8), rng.uniform(1.2, 2.2))
    mesh = blob(radii, rng, 0.18).translated([0, 0, trunk_h + radii[2] * 0.6])
    return [trunk, Part(mesh, _tint(pal.leaves, pal.jitter, rng), "foliage", None)], trunk_r


def _bush(cfg: WorldConfig, rng: np.random.Generator) -> tuple[list[Part], float]:
    r = rng.uniform(0.5, 1.3)
    radii = (r, r * rng.uniform(0.7, 1.2), r * rng.uniform(0.5, 0.8))
    mesh = blob(radii, rng, 0.25).translated([0, 0, radii[2] * 0.6])
    part = Part(
        mesh,
        _tint(cfg.objects.bush, cfg.objects.jitter, rng),
        "foliage",
        ("sphere", min(radii[:2]) * 0.9, 0.0),
        radii[2] * 0.6,
    )
    return [part], max(radii[:2])


def _rock(cfg: WorldConfig, rng: np.random.Generator) -> tuple[list[Part], float]:
    r = rng.uniform(0.3, 1.0)
    radii = (r, r * rng.uniform(0.6, 1.1), r * rng.uniform(0.4, 0.8))
    mesh = blob(radii, rng, 0.3).translated([0, 0, radii[2] * 0.3])
    part = Part(
        mesh,
        _tint(cfg.objects.rock, cfg.objects.jitter, rng),
        "rock",
        ("sphere", min(radii), 0.0),
        radii[2] * 0.3,
    )
    return [part], max(radii[:2])


def _log(cfg: WorldConfig, rng: np.random.Generator) -> tuple[list[Part], float]:
    r, length = rng.uniform(0.12, 0.28), rng.uniform(1.8, 4.0)
    mesh = cylinder(r, length, 8).translated([0, 0, -length / 2]).rotated(rotation_y(np.pi / 2))
    mesh = mesh.translated([0, 0, r * 0.8])
    part = Part(
        mesh,
        _tint(cfg.objects.log, cfg.objects.jitter, rng),
        "bark",
        ("cylinder", r, length),
        offset_z=r * 0.8,
    )
    return [part], length / 2


VERGE_GAP_M = 0.25
"""An obstacle in the verge stands at least this far past the trail surface's nominal edge
(beyond its ragged edge noise, so the trail itself stays free)."""

_MAKERS = {C.TREE: _tree, C.BUSH: _bush, C.ROCK: _rock, C.LOG: _log}


def _candidate(
    layout: Layout, cfg: WorldConfig, radius: float, rng: np.random.Generator
) -> tuple[np.ndarray, bool]:
    """A position beside the trail: mostly near it, some anywhere in the world, a share
    (``verge_obstacles``) in the verge just off the trail surface. Returns (xy, in the verge)."""
    trail = layout.trail
    if rng.uniform() < 0.25:
        return rng.uniform(-cfg.size_m / 2 + 1, cfg.size_m / 2 - 1, 2), False
    i = int(rng.integers(0, len(trail.points)))
    normal = trail.tangent(i)[::-1] * np.array([-1.0, 1.0])
    side = rng.choice([-1.0, 1.0])
    if rng.uniform() < cfg.verge_obstacles:
        offset = trail.half_width[i] + VERGE_GAP_M + radius + rng.uniform(0, cfg.trail.verge_m)
        return trail.points[i] + side * offset * normal, True
    base = trail.half_width[i] + cfg.trail.verge_m + radius + 0.6
    offset = base + min(rng.exponential(cfg.obstacle_band_m / 3), cfg.obstacle_band_m)
    return trail.points[i] + side * offset * normal, False


def _clear(
    layout: Layout,
    cfg: WorldConfig,
    xy: np.ndarray,
    radius: float,
    placed: list[Obstacle],
    in_verge: bool = False,
) -> bool:
    if np.any(np.abs(xy) > cfg.size_m / 2 - 1):
        return False
    iy, ix = layout.texel_index(xy)
    nearest = layout.trail.nearest(xy)
    verge = VERGE_GAP_M if in_verge else cfg.trail.verge_m + 0.5
    if layout.trail_distance[iy, ix] < layout.trail.half_width[nearest] + verge + radius:
        return False
    if layout.material[iy, ix] in (by_name("water").id, by_name("mud").id):
        return False
    return all(np.hypot(*(o.xy - xy)) > o.radius + radius + 0.3 for o in placed)


def place_obstacles(layout: Layout, cfg: WorldConfig, rng: np.random.Generator) -> list[Obstacle]:
    """Every obstacle of the world, in a deterministic order (trees, bushes, rocks, logs)."""
    placed: list[Obstacle] = []
    counts = {C.TREE: cfg.trees, C.BUSH: cfg.bushes, C.ROCK: cfg.rocks, C.LOG: cfg.logs}
    for cls, count in counts.items():
        for _ in range(count):
            parts, radius = _MAKERS[cls](cfg, rng)
            for _attempt in range(30):
                xy, in_verge = _candidate(layout, cfg, radius, rng)
                if _clear(layout, cfg, xy, radius, placed, in_verge):
                    yaw = float(rng.uniform(0, 2 * np.pi))
                    placed.append(Obstacle(int(cls), xy, yaw, radius, parts, cls == C.LOG))
                    break
    return placed
