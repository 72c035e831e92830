"""Painting the terrain texture and obstacle textures from the layout and the biome palette.

Colour comes from the material map texel by texel, so what the camera sees and what ground truth
says cannot drift apart. Colour must not *be* the answer either: each world draws its material
colours, each material has several looks (some borrowing another material's colour) assigned
per region and patch, photographic luminance detail (scikit-image's grass, gravel and brick
photos), and noise gives grain, patches, streaks, wet spots and wheel ruts on top.
"""

from __future__ import annotations

import cv2
import numpy as np

from flint_sim.appearance import (
    DETAIL_SOURCES,
    LookTable,
    detail_field,
    look_table,
    photo_bank,
)
from flint_sim.config import WorldConfig
from flint_sim.noise import fbm
from flint_sim.ontology import CLASSES, by_name
from flint_sim.terrain import Layout


def _luts(cfg: WorldConfig) -> dict[str, np.ndarray]:
    """Per-class lookup tables of the palette's texture strengths (colours come from the looks,
    see :func:`flint_sim.appearance.look_table`; classes without a style stay flat)."""
    n = len(CLASSES)
    luts = {
        "hue": np.zeros((n, 3), np.float32),
        "jitter": np.zeros(n, np.float32),
        "grain": np.zeros(n, np.float32),
        "streaks": np.zeros(n, np.float32),
        "sheen": np.zeros(n, np.float32),
    }
    for name, style in cfg.palette.items():
        i = by_name(name).id
        luts["hue"][i] = style.hue_shift
        luts["jitter"][i], luts["grain"][i], luts["streaks"][i] = (
            style.jitter,
            style.grain,
            style.streaks,
        )
        luts["sheen"][i] = style.sheen
    return luts


def _streak_field(rng: np.random.Generator, m: int) -> np.ndarray:
    """Elongated noise: random texels smeared along one direction (grass blades)."""
    raw = rng.normal(size=(m, m)).astype(np.float32)
    k = 7
    kernel = np.zeros((k, k), np.float32)
    cv2.line(kernel, (0, k - 1), (k - 1, 0), 1.0, 1)
    field = cv2.filter2D(raw, -1, kernel / kernel.sum())
    return field / (field.std() + 1e-6)


def _ruts(layout: Layout) -> np.ndarray:
    """Darkening (0..1) of two wheel ruts either side of the trail centre line."""
    d = layout.trail_distance
    return np.exp(-(((d - 0.55) / 0.14) ** 2)).astype(np.float32)


def paint_terrain(layout: Layout, cfg: WorldConfig, rng: np.random.Generator) -> np.ndarray:
    """RGB colour per texel ``(M, M, 3)`` uint8, indexed like the material map (``[iy, ix]``).

    Each texel takes its material's look for its region and patch (colour drawn per world and
    per look, photographic detail), then grain, patches, hue noise, streaks and ruts on top.
    """
    m, mat = layout.texels, layout.material
    luts = _luts(cfg)
    texel = cfg.size_m / m
    table = look_table(cfg.palette, len(CLASSES), rng)
    look, blend = look_ids(layout, cfg, table, rng)
    patches = fbm(rng, (m, m), 3.0 / texel)
    hue = np.clip(fbm(rng, (m, m), 7.0 / texel), -1.5, 1.5) / 1.5
    # texels are magnified near the camera (nearest sampling): mostly smooth grain, some speckle
    grain = 0.8 * fbm(rng, (m, m), 2.5, octaves=1) + 0.45 * rng.normal(size=(m, m)).astype(
        np.float32
    )
    streaks = _streak_field(rng, m)
    gain = 1 + luts["jitter"][mat] * patches + luts["grain"][mat] * grain
    gain += luts["streaks"][mat] * streaks + detail_field(table, look)
    gain -= _wet_patches(rng, m, texel) * luts["sheen"][mat]
    on_trail = np.isin(mat, [by_name("dirt_trail").id, by_name("dirt_road").id])
    gain -= 0.18 * _ruts(layout) * on_trail
    base = (
        table.rgb[look] * (1 - blend[..., None])
        + table.rgb[_next_look(table, mat, look)] * (blend[..., None])
    )
    rgb = base * gain[..., None] + luts["hue"][mat] * hue[..., None]
    return np.clip(rgb, 0, 255).astype(np.uint8)


def look_ids(
    layout: Layout, cfg: WorldConfig, table: LookTable, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(look id, blend towards the next look) per texel.

    Every ground region draws its own starting look, and a noise field at ``look_patch_m``
    steps through the material's looks within a region; near a step the colour blends into
    the next look over a short band instead of jumping.
    """
    mat, m = layout.material, layout.texels
    pick = rng.integers(0, 1 << 16, int(layout.region.max()) + 1)
    step = np.zeros((m, m), np.float32)
    patch_m = {s.look_patch_m for s in cfg.palette.values()}
    for size in sorted(patch_m):
        field = fbm(rng, (m, m), max(size, 0.5) / layout.texel_m, octaves=2)
        uniform = 1 / (1 + np.exp(-1.7 * field))
        classes = [by_name(n).id for n, s in cfg.palette.items() if s.look_patch_m == size]
        step = np.where(np.isin(mat, classes), uniform, step)
    t = step * table.count[mat]
    k = (pick[layout.region] + t.astype(np.int64)) % table.count[mat]
    blend = np.clip((t - np.floor(t) - 0.8) / 0.2, 0, 1) * (table.count[mat] > 1)
    return (table.first[mat] + k).astype(np.int32), blend.astype(np.float32)


def _next_look(table: LookTable, mat: np.ndarray, look: np.ndarray) -> np.ndarray:
    """The look after ``look`` among its material's looks (wrapping around)."""
    first, count = table.first[mat], table.count[mat]
    return (first + (look - first + 1) % count).astype(np.int32)


def _wet_patches(rng: np.random.Generator, m: int, texel: float) -> np.ndarray:
    """0..1 darkening of wet spots (half a metre to a metre), scaled per material by its sheen."""
    wet = fbm(rng, (m, m), 0.7 / texel, octaves=2)
    return np.clip(wet, 0, 2).astype(np.float32) * np.float32(0.35)


def terrain_texture_image(colour: np.ndarray) -> np.ndarray:
    """The texture image pybullet maps onto the heightfield.

    pybullet's heightfield maps texture column 0 to the world's +x edge and row 0 to its -y
    edge, so the ``[iy, ix]`` colour grid is mirrored in x (checked by the ground-truth tests).
    """
    return np.ascontiguousarray(colour[:, ::-1])


def object_texture(kind: str, rng: np.random.Generator, size: int = 64) -> np.ndarray:
    """A small grey-scale detail texture ``(size, size, 3)`` (bark, foliage or rock).

    Obstacles multiply it with their own colour, so one texture serves every tint of a kind;
    foliage and rock mix in a crop of the grass and gravel photos.
    """
    base: np.ndarray
    if kind == "bark":
        base = _streak_field(rng, size) * 0.5 + fbm(rng, (size, size), 4.0) * 0.3
        base = cv2.resize(base[:, :8], (size, size), interpolation=cv2.INTER_LINEAR)
    elif kind == "foliage":
        base = rng.normal(size=(size, size)) * 0.4 + fbm(rng, (size, size), 6.0) * 0.4
        base = base + _photo_crop("grass", rng, size) * 0.35
    else:
        base = fbm(rng, (size, size), 8.0) * 0.4 + rng.normal(size=(size, size)) * 0.15
        base = base + _photo_crop("gravel", rng, size) * 0.35
    grey = np.clip(200 + 45 * base, 90, 255).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=2)


def _photo_crop(name: str, rng: np.random.Generator, size: int) -> np.ndarray:
    """A random ``size`` crop of a detail photo at half resolution (zero mean, unit std)."""
    photo = photo_bank()[DETAIL_SOURCES.index(name)]
    size_half = (photo.shape[1] // 2, photo.shape[0] // 2)
    half = cv2.resize(photo, size_half, interpolation=cv2.INTER_AREA)
    y, x = rng.integers(0, half.shape[0] - size, 2)
    return half[y : y + size, x : x + size]
