"""World layout as plain arrays: the trail loop, terrain heights and the ground-material map.

Everything here is numpy and OpenCV, no pybullet: the layout is what ground truth is looked up
in, and what the demonstrator plans on, so it is generated once, deterministically from a seed,
and the scene and the texture are both built from it.

Grids are indexed ``[iy, ix]`` with ``iy`` growing with world y and ``ix`` with world x; the world
is the square ``[-size/2, size/2]^2`` centred on the origin.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np

from flint.core.errors import ConfigError
from flint_sim.config import TrailConfig, WorldConfig
from flint_sim.noise import draw, fbm
from flint_sim.ontology import CLASSES, GROUND, TRAVERSABLE, by_name

TRAIL_SPACING_M = 0.25
MIN_CLEAR_MIDDLE_M = 0.5
"""Smallest ``clear_middle_m``: half the Husky's 0.67 m width and the driver's guard margin."""
LANE_SPARE_M = 0.4
"""An across patch needs the trail this much wider than its lane (else it stays at the edge)."""
LANE_RUNUP_M = 3.0
"""The lane beside an across patch stays open this far before and after the patch."""
MIN_LANE_M = 1.1
"""Narrowest ``lane_m``: the Husky's 0.67 m width with the guard's margin on both sides."""


@dataclass
class Trail:
    """A closed centre line with per-point half width and surface material."""

    points: np.ndarray
    """(N, 2) centre line, evenly spaced, closed (the last point connects to the first)."""
    half_width: np.ndarray
    """(N,) half width of the drivable surface at each point."""
    material: np.ndarray
    """(N,) uint8 surface class at each point."""
    edge_noise_m: float

    @property
    def length(self) -> float:
        return float(len(self.points) * TRAIL_SPACING_M)

    def tangent(self, i: np.ndarray | int) -> np.ndarray:
        """Unit tangents (…, 2) at point indices ``i``."""
        n = len(self.points)
        d = self.points[(np.asarray(i) + 1) % n] - self.points[(np.asarray(i) - 1) % n]
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def nearest(self, xy: np.ndarray, hint: int | None = None, window: int = 80) -> int:
        """Index of the centre-line point nearest ``xy``; searches near ``hint`` when given."""
        if hint is None:
            idx = np.arange(len(self.points))
        else:
            idx = (hint + np.arange(-window, window + 1)) % len(self.points)
        d2 = np.sum((self.points[idx] - np.asarray(xy)[None, :2]) ** 2, axis=1)
        return int(idx[int(np.argmin(d2))])


@dataclass
class Layout:
    """The generated world: heights (vertex grid), materials and ground regions (texel grid)."""

    size_m: float
    heights: np.ndarray
    """(Nv, Nv) float32 vertex heights of the heightfield."""
    material: np.ndarray
    """(M, M) uint8 ground class per texel."""
    region: np.ndarray
    """(M, M) uint16 ground-region id per texel (connected areas of one material), from 1."""
    trail_distance: np.ndarray
    """(M, M) float32 distance of each texel centre to the trail centre line (metres)."""
    trail: Trail
    world: WorldConfig | None = None
    """The world as drawn for this log (trail width, bends, relief), for the log's metadata."""

    @property
    def texels(self) -> int:
        return int(self.material.shape[0])

    @property
    def texel_m(self) -> float:
        return self.size_m / self.texels

    def texel_index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(iy, ix) texel indices of world points ``xy`` (…, 2), clipped to the world."""
        xy = np.asarray(xy, dtype=np.float64)
        ij = np.floor((xy + self.size_m / 2) / self.texel_m).astype(np.int64)
        ij = np.clip(ij, 0, self.texels - 1)
        return ij[..., 1], ij[..., 0]

    def material_at(self, xy: np.ndarray) -> np.ndarray:
        """Ground class under world points ``xy`` (…, 2)."""
        iy, ix = self.texel_index(xy)
        return self.material[iy, ix]

    def region_at(self, xy: np.ndarray) -> np.ndarray:
        iy, ix = self.texel_index(xy)
        return self.region[iy, ix]

    def height_at(self, xy: np.ndarray) -> np.ndarray:
        """Bilinear terrain height at world points ``xy`` (…, 2)."""
        n = self.heights.shape[0] - 1
        f = (np.asarray(xy, dtype=np.float64) + self.size_m / 2) / self.size_m * n
        f = np.clip(f, 0, n - 1e-9)
        i0 = np.floor(f).astype(np.int64)
        t = f - i0
        h = self.heights
        x0, y0 = i0[..., 0], i0[..., 1]
        top = h[y0, x0] * (1 - t[..., 0]) + h[y0, x0 + 1] * t[..., 0]
        bot = h[y0 + 1, x0] * (1 - t[..., 0]) + h[y0 + 1, x0 + 1] * t[..., 0]
        return top * (1 - t[..., 1]) + bot * t[..., 1]

    def texel_centres(self, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
        """World (x, y) of texel centres."""
        return np.stack([ix + 0.5, iy + 0.5], axis=-1) * self.texel_m - self.size_m / 2


def _loop(cfg: TrailConfig, rng: np.random.Generator) -> np.ndarray:
    theta = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    r = np.ones_like(theta)
    for k in (2, 3, 4, 5):
        r += cfg.wobble * rng.uniform(0.4, 1.0) / (k - 1) * np.cos(k * theta + rng.uniform(0, 6.3))
    r = cfg.radius_m * np.clip(r, 0.5, None)
    dense = np.stack([r * np.cos(theta), r * np.sin(theta)], axis=1)
    closed = np.vstack([dense, dense[:1]])
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    n = int(s[-1] / TRAIL_SPACING_M)
    target = np.arange(n) * (s[-1] / n)
    return np.stack([np.interp(target, s, closed[:, k]) for k in (0, 1)], axis=1)


def _road_weight(n: int, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """(n,) in [0, 1]: 1 on dirt-road stretches, 0 on trail, smooth 4 m transitions."""
    w = np.zeros(n)
    if fraction <= 0:
        return w
    stretches = int(rng.integers(1, 4))
    for _ in range(stretches):
        start = int(rng.integers(0, n))
        length = int(n * fraction / stretches)
        w[(start + np.arange(length)) % n] = 1.0
    ramp = int(4.0 / TRAIL_SPACING_M)
    kernel = np.ones(ramp) / ramp
    padded = np.concatenate([w[-ramp:], w, w[:ramp]])
    return np.convolve(padded, kernel, mode="same")[ramp:-ramp]


def make_trail(cfg: TrailConfig, rng: np.random.Generator) -> Trail:
    """A closed trail loop with dirt-road stretches, from the trail config."""
    trail_cls, road_cls = _ground_class(cfg.material), by_name("dirt_road").id
    points = _loop(cfg, rng)
    w = _road_weight(len(points), cfg.road_fraction, rng)
    half = cfg.half_width_m + w * (cfg.road_half_width_m - cfg.half_width_m)
    material = np.where(w > 0.5, road_cls, trail_cls).astype(np.uint8)
    return Trail(points, half.astype(np.float64), material, cfg.edge_noise_m)


def _ground_class(name: str) -> int:
    cls = by_name(name)
    if cls.id not in GROUND:
        raise ConfigError(f"{name!r} is not a ground material; use one of {_ground_names()}")
    return cls.id


def _ground_names() -> str:
    return ", ".join(CLASSES[g].name for g in GROUND)


def _trail_fields(trail: Trail, m: int, size: float) -> tuple[np.ndarray, np.ndarray]:
    """(distance to centre line in metres, nearest centre-line index) per texel."""
    texel = size / m
    pix = ((trail.points + size / 2) / texel - 0.5).round().astype(np.int32)
    mask = np.ones((m, m), np.uint8)
    cv2.polylines(mask, [pix.reshape(-1, 1, 2)], isClosed=True, color=0, thickness=1)
    dist, labels = cv2.distanceTransformWithLabels(
        mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE, labelType=cv2.DIST_LABEL_PIXEL
    )
    zy, zx = np.nonzero(mask == 0)  # row-major: the order OpenCV numbers zero pixels in
    zero_xy = (np.stack([zx, zy], axis=1) + 0.5) * texel - size / 2
    nearest = np.empty(len(zero_xy), np.int32)
    for start in range(0, len(zero_xy), 2048):
        block = zero_xy[start : start + 2048]
        d2 = ((block[:, None, :] - trail.points[None, :, :]) ** 2).sum(-1)
        nearest[start : start + 2048] = np.argmin(d2, axis=1)
    return dist * texel, nearest[np.asarray(labels, np.int64) - 1]


def _background(cfg: WorldConfig, rng: np.random.Generator, m: int) -> np.ndarray:
    if not cfg.ground:
        raise ConfigError(f"world {cfg.name!r} needs at least one background material in 'ground'")
    ids = [_ground_class(name) for name in cfg.ground]
    cells = cfg.ground_feature_m / (cfg.size_m / m)
    scores = [fbm(rng, (m, m), cells) + 1.2 * np.log(max(w, 1e-3)) for w in cfg.ground.values()]
    return np.asarray(ids, np.uint8)[np.argmax(np.stack(scores), axis=0)]


def _hazard_kinds(cfg: WorldConfig) -> list[int]:
    return (
        [by_name("water").id] * cfg.puddles
        + [by_name("mud").id] * cfg.mud_patches
        + [by_name("rubble").id] * cfg.rubble_patches
        + [by_name("tall_grass").id] * cfg.tall_grass_patches
    )


def _paint_patches(
    material: np.ndarray,
    cfg: WorldConfig,
    trail: Trail,
    nearest: np.ndarray,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Noisy discs of water, mud, rubble and tall grass beside the trail: most clear of the
    verge, a share (``edge_hazards``) at the trail's edge where a planner meets them, and of
    those a share (``lane_hazards``) across the trail's middle, a lane of ``lane_m`` kept at the
    other side. Returns two (M, M) bool maps: the texels the trail and verge must not repaint
    (edge and across patches, lanes excluded), and those of the across patches, where the
    trail's drivable middle is not restored either."""
    texel = cfg.size_m / material.shape[0]
    edge = np.zeros(material.shape, bool)
    across = np.zeros(material.shape, bool)
    lanes = np.zeros(material.shape, bool)
    placed: list[tuple[int, float, float]] = []  # across patches: trail index, side, radius
    for cls in _hazard_kinds(cfg):
        i = int(rng.integers(0, len(trail.points)))
        radius = draw(rng, cfg.patch_radius_m)
        normal = trail.tangent(i)[::-1] * np.array([-1.0, 1.0])
        side = rng.choice([-1.0, 1.0])
        at_edge = rng.uniform() < cfg.edge_hazards
        # drawn only where across patches are asked for, so worlds without them stay as they were
        cross = at_edge and cfg.lane_hazards > 0 and rng.uniform() < cfg.lane_hazards
        cross = cross and 2 * trail.half_width[i] >= cfg.lane_m + LANE_SPARE_M
        # never a slalom: no across patch near one whose lane is on the other side
        cross = cross and not any(
            o_side != side and _along(trail, i, o_i) < 1.4 * (radius + o_r) + 2 * LANE_RUNUP_M
            for o_i, o_side, o_r in placed
        )
        if cross:  # centred on the trail's hazard side, reaching over the centre line
            placed.append((i, side, radius))
            offset = trail.half_width[i] * rng.uniform(0.1, 0.6)
        elif at_edge:  # centred just outside the trail surface: it eats the verge and the side
            offset = trail.half_width[i] + 0.3 * radius + rng.uniform(0, cfg.trail.verge_m)
        else:
            offset = trail.half_width[i] + cfg.trail.verge_m + 0.5 + radius + rng.uniform(0, 5)
        centre = trail.points[i] + side * offset * normal
        painted = _paint_blob(material, centre, radius, cls, cfg.size_m, texel, rng)
        if painted is None or not at_edge:
            continue
        edge[painted] = True
        if cross:
            across[painted] = True
            _mark_lane(lanes, cfg, trail, nearest, i, -side, radius)
    # a lane stays open whatever else was painted on it: trail and verge repaint it
    return edge & ~lanes, across & ~lanes


def _along(trail: Trail, i: int, j: Any) -> Any:
    """Distance along the closed trail between point ``i`` and point(s) ``j`` (metres)."""
    n = len(trail.points)
    return np.abs((j - i + n // 2) % n - n // 2) * TRAIL_SPACING_M


def _mark_lane(
    lanes: np.ndarray,
    cfg: WorldConfig,
    trail: Trail,
    nearest: np.ndarray,
    i: int,
    side: float,
    radius: float,
) -> None:
    """Mark the lane beside an across patch at trail point ``i``: from ``lane_m`` inside the
    trail's edge on ``side`` out over the verge, along the patch and ``LANE_RUNUP_M`` before and
    after it, so the driver can move over before the patch starts."""
    m = lanes.shape[0]
    texel = cfg.size_m / m
    reach = radius * 1.4 + LANE_RUNUP_M + trail.half_width[i] + cfg.trail.verge_m
    lo = ((trail.points[i] - reach + cfg.size_m / 2) / texel).astype(int).clip(0, m)
    hi = ((trail.points[i] + reach + cfg.size_m / 2) / texel).astype(int).clip(0, m)
    iy, ix = np.mgrid[lo[1] : hi[1], lo[0] : hi[0]]
    k = nearest[iy, ix]
    along = _along(trail, i, k)
    tangent = trail.tangent(k)
    normal = np.stack([-tangent[..., 1], tangent[..., 0]], axis=-1)
    xy = np.stack([ix, iy], axis=-1) * texel + texel / 2 - cfg.size_m / 2
    lateral = side * np.sum((xy - trail.points[k]) * normal, axis=-1)
    half = trail.half_width[k]
    band = (lateral >= half - cfg.lane_m) & (lateral <= half + cfg.trail.verge_m)
    lanes[iy, ix] |= band & (along <= radius * 1.4 + LANE_RUNUP_M)


def _paint_blob(
    material: np.ndarray,
    centre: np.ndarray,
    radius: float,
    cls: int,
    size: float,
    texel: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Paint a noisy disc; returns the (rows, cols) it painted, None if outside the world."""
    r_px = int(np.ceil(radius * 1.4 / texel)) + 2
    cx, cy = ((centre + size / 2) / texel).astype(int)
    y0, y1 = max(cy - r_px, 0), min(cy + r_px, material.shape[0])
    x0, x1 = max(cx - r_px, 0), min(cx + r_px, material.shape[1])
    if y1 <= y0 or x1 <= x0:
        return None
    yy, xx = np.mgrid[y0:y1, x0:x1]
    d = np.hypot(
        (xx + 0.5) * texel - size / 2 - centre[0], (yy + 0.5) * texel - size / 2 - centre[1]
    )
    wobble = 1 + 0.3 * fbm(rng, (y1 - y0, x1 - x0), max(2.0, r_px / 2))
    inside = d < radius * wobble
    material[y0:y1, x0:x1][inside] = cls
    return yy[inside], xx[inside]


def _regions(material: np.ndarray) -> np.ndarray:
    """Connected areas of equal material, numbered from 1 (uint16)."""
    region = np.zeros(material.shape, np.int32)
    next_id = 1
    for cls in np.unique(material):
        count, labels = cv2.connectedComponents((material == cls).astype(np.uint8), connectivity=4)
        region[labels > 0] = labels[labels > 0] + next_id - 1
        next_id += count - 1
    if next_id > 60000:
        raise ConfigError(
            f"world has {next_id} ground regions, too many for mono16 instances; "
            "raise ground_feature_m or lower texture_px"
        )
    return region.astype(np.uint16)


def _heights(cfg: WorldConfig, rng: np.random.Generator, dist_v: np.ndarray) -> np.ndarray:
    n = cfg.terrain_cells + 1
    cell = cfg.size_m / cfg.terrain_cells
    h = fbm(rng, (n, n), cfg.relief_wavelength_m / cell, octaves=3) * cfg.relief_m
    smooth = cv2.GaussianBlur(h, (0, 0), sigmaX=6.0 / cell)
    near = np.clip(1.0 - (dist_v - 3.0) / 6.0, 0.0, 1.0)  # flatten the trail's cross slope
    return (h * (1 - near) + smooth * near).astype(np.float32)


def drawn_world(cfg: WorldConfig, rng: np.random.Generator) -> WorldConfig:
    """The world with its per-log draws made: trail half width and bends, terrain relief."""
    t = cfg.trail
    trail = replace(
        t,
        half_width_m=_draw_or(
            rng, t.half_width_range_m, t.half_width_m, "trail.half_width_range_m"
        ),
        wobble=_draw_or(rng, t.wobble_range, t.wobble, "trail.wobble_range"),
    )
    relief = _draw_or(rng, cfg.relief_range_m, cfg.relief_m, "relief_range_m")
    return replace(cfg, trail=trail, relief_m=relief)


def _draw_or(rng: np.random.Generator, bounds: list[float], fixed: float, what: str) -> float:
    """A draw from ``bounds``, or ``fixed`` when the range is empty (always one rng draw, so the
    streams after it do not shift when a range is switched off)."""
    value = float(rng.uniform())
    if not bounds:
        return fixed
    if len(bounds) != 2 or bounds[0] > bounds[1]:
        raise ConfigError(f"{what} must be [low, high] with low <= high, or [], got {bounds}")
    return bounds[0] + value * (bounds[1] - bounds[0])


def generate_layout(cfg: WorldConfig, rng: np.random.Generator) -> Layout:
    """The full layout of a world: trail, materials, regions and heights, from ``rng`` (after
    the per-log draws of :func:`drawn_world`, recorded in ``Layout.world``)."""
    _check_traversable_corridor(cfg)
    cfg = drawn_world(cfg, rng)
    m = cfg.texture_px
    trail = make_trail(cfg.trail, rng)
    if cfg.trail.radius_m * (1 + cfg.trail.wobble) + cfg.trail.road_half_width_m > cfg.size_m / 2:
        raise ConfigError(
            f"trail loop (radius {cfg.trail.radius_m} m, wobble {cfg.trail.wobble}) does not fit "
            f"a {cfg.size_m} m world: raise size_m or lower trail.radius_m"
        )
    dist, nearest = _trail_fields(trail, m, cfg.size_m)
    material = _background(cfg, rng, m)
    edge_patches, across = _paint_patches(material, cfg, trail, nearest, rng)
    edge = np.clip(fbm(rng, (m, m), 1.0 / (cfg.size_m / m)), -1, 1) * trail.edge_noise_m
    ragged = dist + edge
    verge = (ragged < trail.half_width[nearest] + cfg.trail.verge_m) & ~edge_patches
    material[verge] = _ground_class(cfg.trail.verge_material)
    on_trail = (ragged < trail.half_width[nearest]) & ~edge_patches
    material[on_trail] = trail.material[nearest][on_trail]
    middle = dist < np.maximum(trail.half_width[nearest] * 0.5, cfg.clear_middle_m)
    middle &= ~across
    material[middle] = trail.material[nearest][middle]  # the centre line stays drivable
    n_v = cfg.terrain_cells + 1
    dist_v = cv2.resize(dist, (n_v, n_v), interpolation=cv2.INTER_LINEAR)
    heights = _heights(cfg, rng, dist_v)
    return Layout(cfg.size_m, heights, material, _regions(material), dist, trail, cfg)


def _check_traversable_corridor(cfg: WorldConfig) -> None:
    if cfg.lane_hazards > 0 and cfg.lane_m < MIN_LANE_M:
        raise ConfigError(
            f"world.lane_m={cfg.lane_m} is too narrow a lane beside hazards across the trail: "
            f"use at least {MIN_LANE_M} m (the Husky's width and the driver's margins)"
        )
    if cfg.clear_middle_m < MIN_CLEAR_MIDDLE_M:
        raise ConfigError(
            f"world.clear_middle_m={cfg.clear_middle_m} leaves no room for a Husky between edge "
            f"hazards: use at least {MIN_CLEAR_MIDDLE_M} m (half its width plus the driver's margin)"
        )
    for name in (cfg.trail.material, cfg.trail.verge_material):
        if by_name(name).traversable != TRAVERSABLE:
            raise ConfigError(f"trail surfaces must be traversable for a Husky; {name!r} is not")
