"""Appearance that is not the answer: colours drawn per world, several looks per material,
photographic detail, lookalike colours, and wet ground that mirrors the sky."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flint_sim.appearance import (
    DETAIL_SOURCES,
    detail_field,
    jitter_hsv,
    jitter_objects,
    look_table,
    photo_bank,
)
from flint_sim.config import CameraConfig, MaterialStyle, ObjectPalette
from flint_sim.ontology import CLASSES, C, by_name
from flint_sim.simulation import Simulation
from flint_sim.terrain import generate_layout
from flint_sim.texture import look_ids, paint_terrain


@pytest.fixture(scope="module")
def layout(world_factory):
    world = world_factory()
    return world, generate_layout(world, np.random.default_rng(7))


def _class_means(rgb: np.ndarray, material: np.ndarray) -> dict[int, np.ndarray]:
    return {
        int(c): rgb[material == c].reshape(-1, 3).astype(float).mean(0)
        for c in np.unique(material)
        if (material == c).sum() > 500
    }


def test_two_seeds_of_one_biome_paint_different_material_colours(layout) -> None:
    world, lay = layout
    a = _class_means(paint_terrain(lay, world, np.random.default_rng(1)), lay.material)
    b = _class_means(paint_terrain(lay, world, np.random.default_rng(2)), lay.material)
    shifts = [np.abs(a[c] - b[c]).max() for c in a]
    assert len(shifts) >= 4
    assert np.median(shifts) > 4.0, f"per-class mean colour shifts {np.round(shifts, 1)}"
    same = _class_means(paint_terrain(lay, world, np.random.default_rng(1)), lay.material)
    assert all(np.array_equal(a[c], same[c]) for c in a), "equal seeds paint equal textures"


def test_one_material_has_several_looks_within_a_world(world_factory) -> None:
    """Regions of one material differ in colour much more than with a single, fixed look (over
    six layouts: one small world has only a few regions of each material)."""
    world = world_factory()
    plain = {
        n: dataclasses.replace(
            s, looks=1, world_hsv_jitter=[0, 0, 0], look_hsv_jitter=[0, 0, 0], lookalike_prob=0
        )
        for n, s in world.palette.items()
    }
    spreads: dict[str, list[float]] = {"looks": [], "plain": []}
    for seed in range(6):
        lay = generate_layout(world, np.random.default_rng(seed))
        for name, palette in (("looks", world.palette), ("plain", plain)):
            w = dataclasses.replace(world, palette=palette)
            rgb = paint_terrain(lay, w, np.random.default_rng(3)).astype(float)
            spreads[name].append(_region_spread(rgb, lay))
    assert np.mean(spreads["looks"]) > 1.25 * np.mean(spreads["plain"]), spreads


def test_looks_are_assigned_per_region_and_patch(layout) -> None:
    world, lay = layout
    rng = np.random.default_rng(5)
    table = look_table(world.palette, len(CLASSES), rng)
    look, blend = look_ids(lay, world, table, rng)
    for c in np.unique(lay.material):
        used = np.unique(look[lay.material == c])
        first, n = table.first[c], table.count[c]
        assert ((used >= first) & (used < first + n)).all()
        if (lay.material == c).sum() > 5000 and n > 1:
            assert len(used) == n, f"{CLASSES[c].name} uses every look"
    assert 0 < (blend > 0).mean() < 0.4 and blend.max() <= 1


def _region_spread(rgb: np.ndarray, lay) -> float:
    """Median over materials of the spread (std, DN) of region mean colours."""
    out = []
    for c in np.unique(lay.material):
        regions = [r for r in np.unique(lay.region[lay.material == c])]
        means = [rgb[lay.region == r].mean(0) for r in regions if (lay.region == r).sum() > 200]
        if len(means) >= 4:
            out.append(np.std(means, axis=0).mean())
    assert out, "no material with enough regions"
    return float(np.median(out))


def test_lookalike_looks_borrow_the_other_materials_colour() -> None:
    mud = MaterialStyle([70, 50, 35], looks=4, lookalikes=["dirt_road"], lookalike_prob=1.0)
    mud.look_hsv_jitter = mud.world_hsv_jitter = [0.0, 0.0, 0.0]
    road = MaterialStyle([200, 170, 130], looks=1)
    road.look_hsv_jitter = road.world_hsv_jitter = [0.0, 0.0, 0.0]
    table = look_table({"mud": mud, "dirt_road": road}, len(CLASSES), np.random.default_rng(0))
    first, n = table.first[C.MUD], table.count[C.MUD]
    for rgb in table.rgb[first : first + n]:
        share = (rgb - np.array(mud.rgb)) / (np.array(road.rgb) - np.array(mud.rgb))
        assert np.allclose(share, share[0], atol=0.02) and 0.55 < share[0] < 0.95


def test_detail_photos_are_scikit_image_photos_used_as_luminance() -> None:
    bank = photo_bank()
    assert bank.shape == (len(DETAIL_SOURCES), 512, 512)
    assert not bank[0].any(), "'noise' adds no photo"
    for k in range(1, len(DETAIL_SOURCES)):
        assert abs(bank[k].mean()) < 1e-3 and bank[k].std() == pytest.approx(1.0, abs=1e-3)
    grass = MaterialStyle(looks=2, detail=["grass"], detail_strength=0.3)
    noise = MaterialStyle(looks=2, detail=["noise"])
    table = look_table({"gravel": grass, "mud": noise}, len(CLASSES), np.random.default_rng(0))
    look = np.full((64, 64), table.first[C.GRAVEL], np.int32)
    look[32:] = table.first[C.MUD]
    field = detail_field(table, look)
    assert field[:32].std() > 0.1 and not field[32:].any()


def test_unknown_detail_source_is_a_config_error() -> None:
    from flint.core.errors import ConfigError

    with pytest.raises(ConfigError, match="detail"):
        look_table(
            {"mud": MaterialStyle(detail=["marble"])}, len(CLASSES), np.random.default_rng(0)
        )


def test_hsv_jitter_stays_within_its_spread() -> None:
    import colorsys

    rng = np.random.default_rng(0)
    base = np.array([120.0, 90.0, 60.0])
    h0, s0, v0 = colorsys.rgb_to_hsv(*(base / 255))
    for _ in range(50):
        h, s, v = colorsys.rgb_to_hsv(*(jitter_hsv(base, [10.0, 0.2, 0.1], rng) / 255))
        dh = (h - h0 + 0.5) % 1.0 - 0.5
        assert abs(dh) * 360 <= 10.0 + 1e-6 and abs(s / s0 - 1) <= 0.2 + 1e-6
        assert abs(v / v0 - 1) <= 0.1 + 1e-6
    np.testing.assert_allclose(jitter_hsv(base, [0, 0, 0], rng), base, atol=1e-9)


def test_obstacle_colours_are_drawn_per_world() -> None:
    pal = ObjectPalette()
    a = jitter_objects(pal, np.random.default_rng(1))
    b = jitter_objects(pal, np.random.default_rng(2))
    assert a.leaves != b.leaves and a.rock != b.rock
    assert a == jitter_objects(pal, np.random.default_rng(1))


def test_water_mirrors_the_sky(world_factory) -> None:
    """Looking at a puddle from a few metres, water pixels move towards the sky colour."""
    world = world_factory(haze=0.0)
    cam = CameraConfig(width=160, height=85, photometrics=False, texture_filter=0.0, shadows=False)
    with Simulation(world, 4, camera=cam) as sim:
        lay = sim.layout
        water = np.argwhere(lay.material == by_name("water").id)
        target = lay.texel_centres(*water[len(water) // 2])
        start = lay.trail.points[lay.trail.nearest(target)]
        heading = (target - start) / np.linalg.norm(target - start)
        sim.teleport(target - 3.5 * heading, float(np.arctan2(heading[1], heading[0])))
        T = sim.robot.T_world_base()
        wet = sim.rig.render(T, sim.light, t_s=0.0)
        sim.rig.cfg = dataclasses.replace(cam, wet_reflections=False)
        dry = sim.rig.render(T, sim.light, t_s=0.0)
    mask = wet.semantic == C.WATER
    assert mask.sum() > 100
    sky = np.asarray(world.sky_horizon, float)
    d_wet = np.abs(wet.rgb[mask] - sky).mean()
    d_dry = np.abs(dry.rgb[mask] - sky).mean()
    assert d_wet < d_dry - 3, (d_wet, d_dry)
    others = ~np.isin(wet.semantic, [C.WATER, C.MUD])
    np.testing.assert_array_equal(wet.rgb[others], dry.rgb[others])
    np.testing.assert_array_equal(wet.semantic, dry.semantic)
