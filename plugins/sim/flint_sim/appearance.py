"""Per-world appearance draws: palette jitter, several looks per material, photographic detail.

A model that reads traversability off a pixel's colour learns the palette, not the world. So
each world draws its material colours around the biome palette, each material gets several
looks (colour, detail photo, detail scale and orientation), some of which borrow another
material's colour, and looks are assigned per ground region and per patch. The photos are
scikit-image's bundled grey-scale ``grass``, ``gravel`` and ``brick`` (512 x 512, no download),
used as luminance detail only: the colour still comes from the palette and the material map.
"""

from __future__ import annotations

import colorsys
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np

from flint.core.errors import ConfigError
from flint_sim.config import MaterialStyle, ObjectPalette
from flint_sim.ontology import by_name

#: Detail sources a look can draw; "noise" adds no photo (procedural grain only).
DETAIL_SOURCES = ("noise", "grass", "gravel", "brick")
PHOTO_PX = 512


@cache
def photo_bank() -> np.ndarray:
    """``(len(DETAIL_SOURCES), 512, 512)`` float32 detail: each photo high-passed (its uneven
    illumination removed) to zero mean and unit std; the "noise" slot is zero."""
    from skimage import data

    bank = np.zeros((len(DETAIL_SOURCES), PHOTO_PX, PHOTO_PX), np.float32)
    for k, name in enumerate(DETAIL_SOURCES[1:], start=1):
        grey = getattr(data, name)().astype(np.float32)[:PHOTO_PX, :PHOTO_PX]
        high = grey - cv2.GaussianBlur(grey, (0, 0), 24.0)
        bank[k] = (high - high.mean()) / (high.std() + 1e-6)
    bank.setflags(write=False)
    return bank


def jitter_hsv(
    rgb: Sequence[float] | np.ndarray, spread: Sequence[float], rng: np.random.Generator
) -> np.ndarray:
    """``rgb`` (0-255) moved in hue by up to ± ``spread[0]`` degrees and in saturation and value
    by up to ± ``spread[1]``, ``spread[2]`` relative (uniform draws, always three of them)."""
    if len(spread) != 3:
        raise ConfigError(f"an hsv jitter is [hue_deg, saturation, value], got {list(spread)}")
    dh, ds, dv = rng.uniform(-1.0, 1.0, 3) * np.asarray(spread, np.float64)
    h, s, v = colorsys.rgb_to_hsv(*(np.clip(np.asarray(rgb, np.float64), 0, 255) / 255.0))
    r, g, b = colorsys.hsv_to_rgb((h + dh / 360.0) % 1.0, min(s * (1 + ds), 1.0), v * (1 + dv))
    return np.clip(np.array([r, g, b]) * 255.0, 0, 255)


@dataclass(frozen=True)
class Look:
    """One look of a material: colour, detail photo and how the photo is laid on the texels."""

    rgb: np.ndarray
    source: int
    """Index into :data:`DETAIL_SOURCES`."""
    scale: float
    """Photo pixels per texel."""
    angle: float
    """Rotation of the photo on the ground (radians)."""
    offset: tuple[float, float]
    strength: float


def world_colours(
    palette: dict[str, MaterialStyle], rng: np.random.Generator
) -> dict[str, np.ndarray]:
    """This world's colour of every material: the biome colour moved by ``world_hsv_jitter``."""
    return {n: jitter_hsv(s.rgb, s.world_hsv_jitter, rng) for n, s in sorted(palette.items())}


def draw_looks(
    name: str,
    style: MaterialStyle,
    colours: dict[str, np.ndarray],
    rng: np.random.Generator,
) -> list[Look]:
    """``style.looks`` looks of material ``name`` around its world colour ``colours[name]``."""
    unknown = [d for d in style.detail if d not in DETAIL_SOURCES]
    if unknown or not style.detail:
        raise ConfigError(
            f"palette.{name}.detail must name some of {', '.join(DETAIL_SOURCES)}, got "
            f"{list(style.detail)}"
        )
    return [_look(name, style, colours, rng) for _ in range(max(1, style.looks))]


def _look(
    name: str, style: MaterialStyle, colours: dict[str, np.ndarray], rng: np.random.Generator
) -> Look:
    base = colours[name]
    alike = [a for a in style.lookalikes if a in colours]
    if alike and rng.uniform() < style.lookalike_prob:
        other = colours[alike[int(rng.integers(0, len(alike)))]]
        mix = rng.uniform(0.6, 0.9)
        base = base * (1 - mix) + other * mix
    rgb = jitter_hsv(base, style.look_hsv_jitter, rng)
    source = DETAIL_SOURCES.index(style.detail[int(rng.integers(0, len(style.detail)))])
    lo, hi = style.detail_scale if len(style.detail_scale) == 2 else (1.0, 1.0)
    return Look(
        rgb=rgb,
        source=source,
        scale=float(rng.uniform(lo, hi)),
        angle=float(rng.uniform(0, 2 * np.pi)),
        offset=(float(rng.uniform(0, PHOTO_PX)), float(rng.uniform(0, PHOTO_PX))),
        strength=float(style.detail_strength * rng.uniform(0.6, 1.2)),
    )


@dataclass(frozen=True)
class LookTable:
    """Every look of every material, flattened: per-look arrays indexed by a look id."""

    rgb: np.ndarray
    """(L, 3) float32 colour per look id."""
    params: np.ndarray
    """(L, 7) float32: source, scale*cos, scale*sin, offset u, offset v, strength, unused."""
    first: np.ndarray
    """(classes,) int: the first look id of each class."""
    count: np.ndarray
    """(classes,) int: how many looks each class has (1 for classes without a style)."""


def look_table(
    palette: dict[str, MaterialStyle], n_classes: int, rng: np.random.Generator
) -> LookTable:
    """Draw this world's colours and looks; classes without a style get one grey look."""
    colours = world_colours(palette, rng)
    by_class: dict[int, list[Look]] = {
        by_name(name).id: draw_looks(name, style, colours, rng)
        for name, style in sorted(palette.items())
    }
    grey = Look(np.full(3, 128.0), 0, 1.0, 0.0, (0.0, 0.0), 0.0)
    first, count = np.zeros(n_classes, int), np.ones(n_classes, int)
    rows: list[Look] = []
    for cls in range(n_classes):
        looks = by_class.get(cls, [grey])
        first[cls], count[cls] = len(rows), len(looks)
        rows.extend(looks)
    rgb = np.array([lk.rgb for lk in rows], np.float32)
    params = np.array([_params(lk) for lk in rows], np.float32)
    return LookTable(rgb, params, first, count)


def _params(look: Look) -> list[float]:
    c, s = np.cos(look.angle) * look.scale, np.sin(look.angle) * look.scale
    return [look.source, c, s, look.offset[0], look.offset[1], look.strength, 0.0]


def detail_field(table: LookTable, look: np.ndarray) -> np.ndarray:
    """Luminance detail ``(M, M)`` float32: each texel samples its look's photo, rotated,
    scaled and shifted per look, times the look's strength (one pass per look keeps the memory
    at a few texel maps)."""
    m = look.shape[0]
    out = np.zeros(m * m, np.float32)
    flat = look.ravel()
    bank = photo_bank()
    for k in np.flatnonzero(np.bincount(flat, minlength=len(table.params))):
        source, c, s, du, dv, strength, _ = table.params[k]
        if source == 0 or strength == 0:
            continue
        idx = np.flatnonzero(flat == k)
        iy, ix = np.divmod(idx, m)
        iy, ix = iy.astype(np.float32), ix.astype(np.float32)
        u = (ix * c - iy * s + du).astype(np.int32) % PHOTO_PX
        v = (ix * s + iy * c + dv).astype(np.int32) % PHOTO_PX
        out[idx] = bank[int(source), v, u] * strength
    return out.reshape(m, m)


def jitter_objects(palette: ObjectPalette, rng: np.random.Generator) -> ObjectPalette:
    """The biome's obstacle colours moved by one per-world hsv draw each."""
    names = ("trunk", "leaves", "conifer", "bush", "rock", "log")
    spread = palette.world_hsv_jitter
    moved = {
        n: np.rint(jitter_hsv(getattr(palette, n), spread, rng)).astype(int).tolist() for n in names
    }
    return ObjectPalette(**moved, jitter=palette.jitter, world_hsv_jitter=palette.world_hsv_jitter)
