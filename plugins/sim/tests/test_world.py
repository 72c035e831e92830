"""World generation: seeded, traversable trail corridor, hazards and obstacles beside it."""

from __future__ import annotations

import numpy as np
import pytest

from flint.core.errors import ConfigError
from flint_sim.config import biome_names, load_biome
from flint_sim.obstacles import VERGE_GAP_M, place_obstacles
from flint_sim.ontology import CLASSES, GROUND, TRAVERSABLE, by_name, lut
from flint_sim.terrain import generate_layout
from flint_sim.texture import paint_terrain

TRAV = lut("traversable") == TRAVERSABLE


def _layout(world, seed: int = 0):
    return generate_layout(world, np.random.default_rng(seed))


def test_same_seed_same_world_other_seed_other_world(world) -> None:
    a, b, c = _layout(world, 1), _layout(world, 1), _layout(world, 2)
    assert np.array_equal(a.material, b.material) and np.array_equal(a.heights, b.heights)
    assert np.array_equal(a.trail.points, b.trail.points)
    assert not np.array_equal(a.material, c.material)


def test_trail_middle_is_traversable_and_hazards_meet_its_edge(world_factory) -> None:
    """Without hazards across the trail (``lane_hazards``, whose lanes the demonstrator's
    test drives through) the middle is always drivable."""
    world = world_factory(lane_hazards=0.0)
    lay = _layout(world)
    middle = lay.trail_distance.ravel() < min(
        world.clear_middle_m, 0.5 * lay.trail.half_width.min()
    )
    assert middle.sum() > 1000
    assert TRAV[lay.material.ravel()[middle]].all()
    assert lay.material_at(lay.trail.points).tolist() == lay.trail.material.tolist()
    near = lay.trail_distance.ravel() < lay.trail.half_width.max() + world.trail.verge_m
    assert (~TRAV[lay.material.ravel()[near]]).sum() > 0, "no hazard at the trail's edge"


def test_without_edge_hazards_the_whole_trail_is_traversable(world_factory) -> None:
    lay = _layout(world_factory(edge_hazards=0.0))
    inside = lay.trail_distance.ravel() < lay.trail.half_width.min() - lay.trail.edge_noise_m
    assert TRAV[lay.material.ravel()[inside]].all()


def test_every_hazard_and_background_material_appears(world) -> None:
    lay = _layout(world)
    present = set(np.unique(lay.material).tolist())
    names = ("dirt_trail", "dirt_road", "short_grass", "gravel", "mud", "water", "tall_grass")
    for name in (*names, "rubble", "leaf_litter", "sparse_grass"):
        assert by_name(name).id in present, name


def test_relief_is_gentle(world) -> None:
    lay = _layout(world)
    cell = world.size_m / world.terrain_cells
    slope = np.hypot(*np.gradient(lay.heights, cell))
    assert np.percentile(slope, 99) < 0.35  # under ~20 degrees nearly everywhere


def _edge_gap(lay, o) -> float:
    """Metres between an obstacle's circle and the trail surface's nominal edge."""
    d = np.linalg.norm(lay.trail.points - o.xy, axis=1) - lay.trail.half_width
    return float(d.min() - o.radius)


def test_obstacles_keep_off_the_trail_and_some_line_it(world) -> None:
    lay = _layout(world)
    obstacles = place_obstacles(lay, world, np.random.default_rng(0))
    kinds = {o.cls for o in obstacles}
    assert kinds == {by_name(n).id for n in ("tree", "bush", "rock", "log")}
    gaps = np.array([_edge_gap(lay, o) for o in obstacles])
    assert gaps.min() > VERGE_GAP_M - 0.1, "an obstacle stands on the trail surface"
    in_verge = gaps < world.trail.verge_m
    assert in_verge.sum() >= 0.1 * len(obstacles), "no obstacles close beside the trail"


def test_without_verge_obstacles_all_stand_beyond_the_verge(world_factory) -> None:
    world = world_factory(verge_obstacles=0.0)
    lay = _layout(world)
    for o in place_obstacles(lay, world, np.random.default_rng(0)):
        assert _edge_gap(lay, o) > world.trail.verge_m + 0.4


def test_texture_is_not_flat_colour(world) -> None:
    lay = _layout(world)
    rgb = paint_terrain(lay, world, np.random.default_rng(0)).astype(float)
    for cls in GROUND:
        pixels = rgb[lay.material == cls]
        if len(pixels) > 200:
            assert pixels.std(axis=0).mean() > 4.0, CLASSES[cls].name


def test_biomes_look_different(world_factory) -> None:
    assert set(biome_names()) >= {"forest", "meadow", "arid"}
    means = {}
    for name in ("forest", "meadow", "arid"):
        w = world_factory(name)
        lay = _layout(w)
        means[name] = paint_terrain(lay, w, np.random.default_rng(0)).reshape(-1, 3).mean(0)
    names = list(means)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert np.abs(means[a] - means[b]).max() > 12, (a, b, means)


def test_unknown_biome_lists_the_shipped_ones() -> None:
    with pytest.raises(ConfigError, match="forest"):
        load_biome("moon")


def test_non_traversable_trail_is_rejected(world_factory) -> None:
    with pytest.raises(ConfigError, match="traversable"):
        _layout(world_factory(trail={"radius_m": 20.0, "material": "mud"}))


def test_tall_grass_patches_line_the_trail(world_factory) -> None:
    """Tall-grass patches (on top of the background's, which the verge mostly keeps back) put
    tall grass within the local half width plus the verge of the trail: more than twice as much."""
    tall = by_name("tall_grass").id

    def at_edge(**kw: float) -> int:
        world = world_factory(**kw)
        lay = _layout(world)
        iy, ix = np.indices(lay.material.shape)
        centres = lay.texel_centres(iy.ravel(), ix.ravel())
        nearest = np.array(
            [lay.trail.nearest(c, None, len(lay.trail.points)) for c in centres[::97]]
        )
        local = lay.trail.half_width[nearest] + world.trail.verge_m
        near = lay.trail_distance.ravel()[::97] < local
        return int((lay.material.ravel()[::97][near] == tall).sum())

    without, with_patches = (
        at_edge(tall_grass_patches=0, edge_hazards=1.0),
        at_edge(tall_grass_patches=12, edge_hazards=1.0),
    )
    assert with_patches > 2 * without + 20, (without, with_patches)


def test_edge_hazards_reach_close_beside_the_wheels_but_not_into_the_middle(world_factory) -> None:
    world = world_factory(clear_middle_m=0.7, lane_hazards=0.0)
    lay = _layout(world)
    d, bad = lay.trail_distance.ravel(), ~TRAV[lay.material.ravel()]
    assert not bad[d < 0.7].any()
    assert bad[d < 1.1].any(), "no hazard within 1.1 m of the centre line"
    with pytest.raises(ConfigError, match="clear_middle_m"):
        generate_layout(world_factory(clear_middle_m=0.3), np.random.default_rng(0))


def test_hazards_across_the_trail_leave_a_lane_beside_them(world_factory) -> None:
    """``lane_hazards`` lays some edge patches over the centre line; beside each a lane of
    ``lane_m`` stays drivable. Switched off, the centre line is drivable all round."""
    from flint_sim.demonstrator import side_room

    lay = _layout(world_factory(edge_hazards=1.0, lane_hazards=1.0))
    blocked = ~TRAV[lay.material_at(lay.trail.points)]
    assert blocked.sum() >= 20, "no hazard across the centre line"
    assert side_room(lay).sum(axis=1).min() >= 1.1 + 0.5  # the lane, and the verge beside it
    off = _layout(world_factory(edge_hazards=1.0, lane_hazards=0.0))
    assert TRAV[off.material_at(off.trail.points)].all()
    with pytest.raises(ConfigError, match="lane_m"):
        generate_layout(world_factory(lane_m=0.8, lane_hazards=0.5), np.random.default_rng(0))
