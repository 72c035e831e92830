"""Shadows: why pybullet's tiny-renderer shadow pass is not used, and that ours are real.

The first test documents the renderer's limitation on a synthetic scene (a flat floor and one
pillar): its shadow map is aimed at the world origin, so a pillar 30 m away casts no shadow at
all and a pillar at the origin dims lit ground as much as its shadow. The others check the
simulator's own shadows (``camera.shadows``) with the real world components at small scale.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as p
import pytest

from flint_sim.camera import (
    PixelRays,
    intrinsics,
    linear_depth,
    mount,
    projection_matrix,
    view_matrix,
)
from flint_sim.config import CameraConfig
from flint_sim.ontology import GROUND, C
from flint_sim.render import Lighting
from flint_sim.scene import Scene, quiet_stdout
from flint_sim.shadows import ground_shadow_map, sun_unit
from flint_sim.simulation import Simulation

#: Everything but shadows off, so a pixel difference can only come from shadows.
ONLY_SHADOWS = {
    "photometrics": False,
    "texture_filter": 0.0,
    "wet_reflections": False,
    "height_range_m": [],
    "pitch_range_deg": [],
}


def _pillar_scene(pillar_x: float, sun: tuple[float, float, float]) -> dict[str, np.ndarray]:
    """Render a 4 m pillar at ``pillar_x`` on a floor with and without the renderer's shadows,
    and the ground pixels geometrically in the pillar's shadow."""
    cam = intrinsics(CameraConfig(width=256, height=136))
    with quiet_stdout():
        cid = p.connect(p.DIRECT)
    try:
        floor = p.createVisualShape(p.GEOM_BOX, halfExtents=[60, 60, 0.05], physicsClientId=cid)
        p.createMultiBody(0, -1, floor, [0, 0, -0.05], physicsClientId=cid)
        box = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.5, 0.5, 2.0], physicsClientId=cid)
        p.createMultiBody(0, -1, box, [pillar_x, 0, 2.0], physicsClientId=cid)
        T = mount(CameraConfig(pitch_deg=35, height_m=4.0), 0.0)
        T[:2, 3] = [pillar_x - 8, 0]
        out = {}
        for shadow in (0, 1):
            _, _, rgba, z, seg = p.getCameraImage(
                cam.width,
                cam.height,
                view_matrix(T),
                projection_matrix(cam, 0.1, 150),
                lightDirection=list(sun),
                shadow=shadow,
                renderer=p.ER_TINY_RENDERER,
                physicsClientId=cid,
            )
            out[f"rgb{shadow}"] = np.asarray(rgba).reshape(cam.height, cam.width, 4)[..., :3]
    finally:
        p.disconnect(cid)
    seg = np.asarray(seg).reshape(cam.height, cam.width)
    depth = linear_depth(np.asarray(z).reshape(cam.height, cam.width), 0.1, 150)
    pts = PixelRays.of(cam).back_project(depth, T)
    ground = seg == 0
    march = pts[ground][:, None, :] + np.linspace(0, 10, 200)[None, :, None] * sun_unit(sun)
    hit = (np.abs(march[..., 0] - pillar_x) < 0.5) & (np.abs(march[..., 1]) < 0.5)
    hit &= (march[..., 2] > 0) & (march[..., 2] < 4)
    out["shadowed"] = np.zeros_like(ground)
    out["shadowed"][ground] = hit.any(axis=1)
    out["lit"] = ground & ~out["shadowed"]
    return out


def test_tiny_renderer_shadow_pass_is_not_a_sun_shadow() -> None:
    sun = (0.6, 0.0, 0.8)
    far = _pillar_scene(30.0, sun)
    assert far["shadowed"].sum() > 300
    darker = far["rgb1"].astype(int).sum(-1) < far["rgb0"].astype(int).sum(-1)
    assert not darker[far["shadowed"]].any(), "30 m from the origin: no shadow at all"
    centre = _pillar_scene(0.0, sun)
    darker = centre["rgb1"].astype(int).sum(-1) < centre["rgb0"].astype(int).sum(-1)
    assert darker[centre["lit"]].mean() > 0.3, "at the origin: lit ground is dimmed as well"


@pytest.fixture(scope="module")
def shaded(world_factory):
    """A small forest drive and a pose looking at a patch of obstacle shadow 4 m ahead."""
    sim = Simulation(world_factory(), 2, camera=CameraConfig(width=160, height=85, **ONLY_SHADOWS))
    cover = ground_shadow_map(sim.scene, sun_unit(sim.light.direction))
    lay = sim.layout
    trail = lay.trail
    for i in range(0, len(trail.points), 3):
        ahead = trail.points[i] + 4.0 * trail.tangent(i)
        iy, ix = lay.texel_index(ahead)
        if cover[iy, ix] > 200 and lay.material[iy, ix] in GROUND:
            yaw = float(np.arctan2(*trail.tangent(i)[::-1]))
            sim.teleport(trail.points[i], yaw)
            break
    else:
        pytest.fail("no obstacle shadow 4 m ahead of any trail point")
    yield sim
    sim.close()


def _frame(sim: Simulation, **camera) -> np.ndarray:
    rig, cfg = sim.rig, sim.rig.cfg
    rig.cfg = dataclasses.replace(cfg, **camera)
    try:
        return rig.render(sim.robot.T_world_base(), sim.light, t_s=0.0)
    finally:
        rig.cfg = cfg


def test_camera_shadows_true_changes_pixels_by_darkening_the_ground(shaded) -> None:
    on, off = _frame(shaded, shadows=True), _frame(shaded, shadows=False)
    changed = (on.rgb != off.rgb).any(axis=-1)
    assert changed.sum() > 50, "shadows=true changes pixels"
    assert (on.rgb[changed].astype(int) <= off.rgb[changed]).all(), "shadows only darken"
    assert np.isin(on.semantic[changed], [*GROUND, C.EGO]).all(), "on the ground (and robot)"
    np.testing.assert_array_equal(on.semantic, off.semantic)
    np.testing.assert_array_equal(on.traversable, off.traversable)
    ratio = on.rgb[changed].astype(float).mean() / off.rgb[changed].astype(float).mean()
    share = shaded.light.direct_share()
    assert 1 - share - 0.05 < ratio < 0.97, "about the direct light's share is taken away"


@pytest.mark.parametrize("azimuth_deg", [0.0, 130.0, 250.0])
def test_each_obstacle_shadow_falls_away_from_the_sun(shaded, azimuth_deg: float) -> None:
    """One obstacle at a time, low sun: the shadow's centroid lies down-sun of the obstacle,
    further for taller ones."""
    az, el = np.radians(azimuth_deg), np.radians(30.0)
    sun = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    lay = shaded.layout
    reach = 8.0 / np.tan(el) + 3.0  # the longest shadow stays inside the world
    inside = [o for o in shaded.scene.obstacles if np.abs(o.xy).max() + reach < lay.size_m / 2]
    assert len(inside) >= 5
    for obstacle in inside[:12]:
        alone = Scene(-1, lay, -1, [obstacle])
        cover = ground_shadow_map(alone, sun).astype(float)
        iy, ix = np.nonzero(cover)
        w = cover[iy, ix]
        centroid = lay.texel_centres(np.array([iy @ w / w.sum()]), np.array([ix @ w / w.sum()]))
        offset = centroid[0] - obstacle.xy
        top = max(float(part.mesh.vertices[:, 2].max()) for part in obstacle.parts)
        along = -offset @ sun[:2] / np.linalg.norm(sun[:2])
        across = offset @ np.array([-sun[1], sun[0]]) / np.linalg.norm(sun[:2])
        assert 0.3 * top / np.tan(el) < along < top / np.tan(el) and abs(across) < 0.3


def test_the_robot_casts_its_shadow_ahead_when_the_sun_is_behind(world_factory) -> None:
    bare = world_factory(trees=0, bushes=0, rocks=0, logs=0)
    with Simulation(bare, 0, camera=CameraConfig(width=160, height=85, **ONLY_SHADOWS)) as sim:
        T = sim.robot.T_world_base()
        forward = T[:3, 0]
        el = np.radians(20.0)
        shade = {}
        for name, sign in (("behind", -1.0), ("ahead", 1.0)):
            d = sign * np.cos(el) * forward[:2]
            light = Lighting((float(d[0]), float(d[1]), float(np.sin(el))), (1.0, 1.0, 1.0))
            on = sim.rig.render(T, light, t_s=0.0).rgb
            sim.rig.cfg = dataclasses.replace(sim.rig.cfg, shadows=False)
            off = sim.rig.render(T, light, t_s=0.0).rgb
            sim.rig.cfg = dataclasses.replace(sim.rig.cfg, shadows=True)
            shade[name] = (on.astype(int).sum(-1) < off.astype(int).sum(-1)).sum()
    assert shade["behind"] > 100 and shade["ahead"] == 0


def test_no_shadows_without_direct_light() -> None:
    flat = Lighting((0.0, 0.0, 1.0), (1.0, 1.0, 1.0), ambient=1.0, diffuse=0.0, specular=0.0)
    assert flat.direct_share() == 0.0
    sunny = Lighting((0.3, 0.2, 0.9), (1.0, 1.0, 1.0), ambient=0.6, diffuse=0.45)
    assert 0.2 < sunny.direct_share() < 0.45
