"""Tall grass with height: the sward stands only on tall grass, faces out, looks like its ground
and is labelled tall grass wherever the camera sees it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from flint_sim.config import CameraConfig
from flint_sim.grass import cell_texels, sward_cells, sward_meshes, tiles_in_view
from flint_sim.ontology import C
from flint_sim.render import Lighting
from flint_sim.simulation import Simulation
from flint_sim.terrain import generate_layout

HEIGHT = [0.45, 0.95]
GRASSY = {"short_grass": 0.4, "tall_grass": 0.6}
FLAT = Lighting((0.0, 0.0, 1.0), (1.0, 1.0, 1.0), ambient=1.0, diffuse=0.0, specular=0.0)


@pytest.fixture(scope="module")
def laid(world_factory):
    world = world_factory(tall_grass_height_m=HEIGHT)
    layout = generate_layout(world, np.random.default_rng(4))
    return world, layout, sward_meshes(layout, world, np.random.default_rng(5))


def _triangles(mesh):
    return mesh.vertices[mesh.indices]


def test_the_sward_stands_on_tall_grass_only_and_within_its_height(laid) -> None:
    world, layout, meshes = laid
    assert meshes, "the small forest has tall grass"
    tris = np.concatenate([_triangles(m) for m in meshes])
    # every top triangle's centre lies over tall grass (walls: test_walls_face_away_...)
    centre = tris.mean(axis=1)
    up = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])[:, 2] > 1e-9
    assert up.sum() > 100
    assert (layout.material_at(centre[up, :2]) == C.TALL_GRASS).all()
    ground = layout.height_at(centre[up, :2])
    low, high = world.tall_grass_height_m
    lift = tris[up, :, 2] - layout.height_at(tris[up, :, :2])
    assert lift.min() >= low - 1e-6 and lift.max() <= high + 1e-6
    assert (centre[up, 2] > ground).all()


def test_cells_are_tall_grass_in_every_texel(laid) -> None:
    _, layout, _ = laid
    cells = sward_cells(layout)
    k = cell_texels(layout)
    i, j = np.nonzero(cells)
    assert len(i) > 0
    for n in range(0, len(i), max(1, len(i) // 200)):
        texels = layout.material[i[n] * k : (i[n] + 1) * k, j[n] * k : (j[n] + 1) * k]
        assert (texels == C.TALL_GRASS).all()


def test_walls_face_away_from_the_sward(laid) -> None:
    """Each vertical triangle's winding normal points out of the grass (off tall grass)."""
    _, layout, meshes = laid
    tris = np.concatenate([_triangles(m) for m in meshes])
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    wall = np.abs(n[:, 2]) < 1e-9 * np.linalg.norm(n, axis=1) + 1e-12
    assert wall.sum() > 50
    centre = tris[wall].mean(axis=1)[:, :2]
    out = n[wall, :2] / np.linalg.norm(n[wall, :2], axis=1, keepdims=True)
    cells = sward_cells(layout)
    step = cell_texels(layout) * layout.texel_m

    def cell(xy: np.ndarray) -> np.ndarray:
        ij = np.floor((xy + layout.size_m / 2) / step).astype(int)
        inside = ((ij >= 0) & (ij < cells.shape[0])).all(axis=1)
        ij = np.clip(ij, 0, cells.shape[0] - 1)
        return inside & cells[ij[:, 1], ij[:, 0]]

    assert cell(centre - 0.5 * step * out).all(), "a wall's inside is the sward"
    assert not cell(centre + 0.5 * step * out).any(), "a wall's outside is not"


def test_no_height_range_paints_tall_grass_flat(world_factory) -> None:
    world = world_factory()
    assert world.tall_grass_height_m == []
    layout = generate_layout(world, np.random.default_rng(4))
    assert sward_meshes(layout, world, np.random.default_rng(5)) == []


@pytest.fixture(scope="module")
def grassy(world_factory, request):
    """A small world with plenty of tall grass, seen from along the trail."""
    world = world_factory(haze=0.0, ground=GRASSY, tall_grass_height_m=HEIGHT)
    sim = Simulation(world, 2, camera=CameraConfig(width=160, height=85))
    request.addfinalizer(sim.close)
    return sim


def _views(sim: Simulation, n: int = 6):
    trail = sim.layout.trail
    for i in np.linspace(0, len(trail.points) - 1, n, endpoint=False).astype(int):
        t = trail.tangent(i)
        yaw = np.arctan2(t[1], t[0])
        T = np.eye(4)
        T[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
        T[:2, 3] = trail.points[i]
        T[2, 3] = float(sim.layout.height_at(trail.points[i])) + 0.5
        yield T @ sim.rig.T_base_camera


def test_sward_pixels_are_tall_grass_and_show_their_grounds_colour(grassy: Simulation) -> None:
    """Under flat light the sward's top shows the colour painted on the ground beneath it, and
    every pixel of the sward (top or wall) is labelled tall grass."""
    rig, scene = grassy.rig, grassy.scene
    assert scene.grass_bodies
    seen = tops = 0
    for T_wc in _views(grassy):
        rgb, b = rig._raw(T_wc, FLAT)
        semantic, _ = rig._labels(b, T_wc)
        sward = np.isin(b.seg, scene.grass_bodies)
        seen += int(sward.sum())
        assert (semantic[sward] == C.TALL_GRASS).all()
        assert b.ground[sward].all()
        # tops: pixels whose neighbours share the painted texel colour closely are on the top
        painted = scene.ground_rgb.reshape(-1, 3)[b.texel].astype(np.float32)
        diff = np.abs(rgb - painted).max(axis=-1)
        tops += int((sward & (diff <= 12)).sum())
    assert seen > 500
    # walls carry streaked colour from further in; most sward pixels still match their ground
    assert tops / seen > 0.5


def test_the_sward_hides_what_stands_behind_it(grassy: Simulation, world_factory, request) -> None:
    """The same world with its tall grass painted flat: every pixel the sward changes is now
    the sward (it only adds geometry), and some of them showed other ground or obstacles
    behind the grass, which flat paint never hides."""
    world = world_factory(haze=0.0, ground=GRASSY, tall_grass_height_m=HEIGHT)
    flat = Simulation(
        replace(world, tall_grass_height_m=[]), 2, camera=CameraConfig(width=160, height=85)
    )
    request.addfinalizer(flat.close)
    assert not flat.scene.grass_bodies
    hidden = 0
    for T_wc in _views(grassy):
        _, b = grassy.rig._raw(T_wc, FLAT)
        semantic, _ = grassy.rig._labels(b, T_wc)
        _, b0 = flat.rig._raw(T_wc, FLAT)
        semantic0, _ = flat.rig._labels(b0, T_wc)
        sward = np.isin(b.seg, grassy.scene.grass_bodies)
        changed = semantic != semantic0
        assert not (changed & ~sward).any()
        hidden += int((sward & (semantic0 != C.TALL_GRASS) & (semantic0 != C.SKY)).sum())
    assert hidden > 20


def test_culling_the_sward_changes_no_pixel(grassy: Simulation, monkeypatch) -> None:
    """The renderer is given only the tiles in view, and the frame is the one it renders with
    every tile: same colours, same labels."""
    import flint_sim.render as render

    rig, scene = grassy.rig, grassy.scene
    shown = []
    for T_wc in _views(grassy):
        monkeypatch.setattr(render, "tiles_in_view", tiles_in_view)
        culled, b = rig._raw(T_wc, FLAT)
        shown.append(scene.grass_shown.mean())
        monkeypatch.setattr(render, "tiles_in_view", lambda boxes, *_: np.ones(len(boxes), bool))
        full, b_full = rig._raw(T_wc, FLAT)
        assert scene.grass_shown.all()
        np.testing.assert_array_equal(culled, full)
        np.testing.assert_array_equal(b.seg, b_full.seg)
    assert np.mean(shown) < 0.8, "culling spares the renderer tiles out of view"
