"""Building a world in a private pybullet client: terrain, textures, obstacles and the lookups
that turn a segmentation mask into class and instance ids.

Each world gets its own ``DIRECT`` client, so several worlds (tests, parallel recorders) never
share state, and closing the scene frees everything it made.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
import pybullet as p

from flint_sim.appearance import jitter_objects
from flint_sim.config import WorldConfig
from flint_sim.grass import sward_meshes, tile_boxes
from flint_sim.meshes import Mesh
from flint_sim.obstacles import Obstacle, Part, place_obstacles
from flint_sim.ontology import C
from flint_sim.terrain import Layout
from flint_sim.texture import object_texture, paint_terrain, terrain_texture_image

TEXTURE_KINDS = ("bark", "foliage", "rock")


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence pybullet's C-level prints (connect banner, URDF inertia warnings)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


@dataclass
class Scene:
    """A built world: the pybullet client, its bodies and id lookups by body unique id."""

    client: int
    layout: Layout
    terrain: int
    obstacles: list[Obstacle]
    body_class: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint8))
    """Class id per pybullet body id (terrain bodies are resolved through the material map)."""
    body_instance: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint16))
    obstacle_bodies: list[int] = field(default_factory=list)
    grass_bodies: list[int] = field(default_factory=list)
    """The tall-grass sward's bodies (``flint_sim.grass``; visual only)."""
    grass_boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    """(T, 2, 3) bounds of each sward body, for culling per frame."""
    grass_shown: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    ground_rgb: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3), np.uint8))
    """(M, M, 3) painted colour per texel, indexed like the material map (kept for checks)."""

    @property
    def instance_offset(self) -> int:
        """Ground regions get instance ids above the obstacles'."""
        return len(self.obstacles)

    def register(self, body: int, cls: int, instance: int) -> None:
        size = max(body + 1, len(self.body_class))
        if size > len(self.body_class):
            self.body_class = np.pad(self.body_class, (0, size - len(self.body_class)))
            self.body_instance = np.pad(self.body_instance, (0, size - len(self.body_instance)))
        self.body_class[body] = cls
        self.body_instance[body] = instance

    def show_sward(self, visible: np.ndarray) -> None:
        """Give the renderer only these sward tiles (a transparent body is skipped by pybullet's
        tiny renderer, which otherwise transforms every triangle it has, seen or not)."""
        for k in np.flatnonzero(visible != self.grass_shown):
            alpha = 1.0 if visible[k] else 0.0
            p.changeVisualShape(
                self.grass_bodies[k], -1, rgbaColor=[1, 1, 1, alpha], physicsClientId=self.client
            )
        self.grass_shown = visible.copy()

    def close(self) -> None:
        if p.isConnected(self.client):
            p.disconnect(self.client)


def _load_texture(client: int, image: np.ndarray, folder: Path, name: str) -> int:
    path = folder / f"{name}.bmp"
    cv2.imwrite(str(path), image[:, :, ::-1])
    return int(p.loadTexture(str(path), physicsClientId=client))


def _terrain(client: int, layout: Layout, texture: int) -> int:
    h = layout.heights
    n = h.shape[0]
    cell = layout.size_m / (n - 1)
    shape = p.createCollisionShape(
        p.GEOM_HEIGHTFIELD,
        meshScale=[cell, cell, 1.0],
        heightfieldData=h.astype(np.float64).ravel().tolist(),
        numHeightfieldRows=n,
        numHeightfieldColumns=n,
        physicsClientId=client,
    )
    # Bullet centres a heightfield on its height range; shift it back so z equals the heights.
    z = (float(h.min()) + float(h.max())) / 2
    body = p.createMultiBody(0, shape, basePosition=[0, 0, z], physicsClientId=client)
    p.changeVisualShape(
        body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=client
    )
    p.changeDynamics(body, -1, lateralFriction=1.0, physicsClientId=client)
    return int(body)


def _collision(client: int, part: Part, lying: bool) -> int:
    if part.collision is None:
        return -1
    kind, radius, height = part.collision
    frame = [0.0, 0.0, part.offset_z]
    if kind == "sphere":
        return int(
            p.createCollisionShape(
                p.GEOM_SPHERE, radius=radius, collisionFramePosition=frame, physicsClientId=client
            )
        )
    quat = p.getQuaternionFromEuler([0, np.pi / 2, 0]) if lying else [0, 0, 0, 1]
    return int(
        p.createCollisionShape(
            p.GEOM_CYLINDER,
            radius=radius,
            height=height,
            collisionFramePosition=frame,
            collisionFrameOrientation=quat,
            physicsClientId=client,
        )
    )


def _part_body(
    client: int, obstacle: Obstacle, part: Part, textures: dict[str, int], z: float
) -> int:
    body = p.createMultiBody(
        0,
        _collision(client, part, obstacle.lying),
        _visual(client, part.mesh, part.rgb),
        basePosition=[float(obstacle.xy[0]), float(obstacle.xy[1]), z],
        baseOrientation=p.getQuaternionFromEuler([0, 0, obstacle.yaw]),
        physicsClientId=client,
    )
    p.changeVisualShape(body, -1, textureUniqueId=textures[part.texture], physicsClientId=client)
    return int(body)


def build_scene(layout: Layout, cfg: WorldConfig, rng: np.random.Generator) -> Scene:
    """Connect a pybullet client and build the layout's terrain and obstacles in it.

    Appearance (texture painting, this world's obstacle colours) draws from a child stream of
    ``rng``, so restyling the textures never moves an obstacle.
    """
    (paint_rng,) = rng.spawn(1)
    with quiet_stdout():
        client = int(p.connect(p.DIRECT))
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    with tempfile.TemporaryDirectory(prefix="flint_sim_") as tmp:
        colour = paint_terrain(layout, cfg, paint_rng)
        ground_tex = _load_texture(client, terrain_texture_image(colour), Path(tmp), "terrain")
        textures = {
            k: _load_texture(client, object_texture(k, paint_rng), Path(tmp), k)
            for k in TEXTURE_KINDS
        }
    styled = replace(cfg, objects=jitter_objects(cfg.objects, paint_rng))
    scene = Scene(
        client, layout, _terrain(client, layout, ground_tex), place_obstacles(layout, styled, rng)
    )
    scene.ground_rgb = colour
    scene.register(scene.terrain, C.VOID, 0)
    for instance, obstacle in enumerate(scene.obstacles, start=1):
        z = obstacle_base_z(layout, obstacle)
        for part in obstacle.parts:
            body = _part_body(client, obstacle, part, textures, z)
            scene.register(body, obstacle.cls, instance)
            scene.obstacle_bodies.append(body)
    (grass_rng,) = rng.spawn(1)
    sward = sward_meshes(layout, cfg, grass_rng)
    for mesh in sward:
        body = _mesh_body(client, mesh, ground_tex)
        scene.register(body, C.TALL_GRASS, 0)
        scene.grass_bodies.append(body)
    scene.grass_boxes = tile_boxes(sward)
    scene.grass_shown = np.ones(len(sward), bool)
    return scene


def _visual(client: int, mesh: Mesh, rgb: tuple[float, float, float]) -> int:
    return int(
        p.createVisualShape(
            p.GEOM_MESH,
            vertices=mesh.vertices.tolist(),
            indices=mesh.indices.reshape(-1).tolist(),
            normals=mesh.normals.tolist(),
            uvs=mesh.uvs.tolist(),
            rgbaColor=[*rgb, 1.0],
            physicsClientId=client,
        )
    )


def _mesh_body(client: int, mesh: Mesh, texture: int) -> int:
    """A static, visual-only body of a mesh given in world coordinates."""
    visual = _visual(client, mesh, (1.0, 1.0, 1.0))
    body = p.createMultiBody(0, -1, visual, basePosition=[0, 0, 0], physicsClientId=client)
    p.changeVisualShape(body, -1, textureUniqueId=texture, physicsClientId=client)
    return int(body)


def obstacle_base_z(layout: Layout, obstacle: Obstacle) -> float:
    """Height of an obstacle body's origin: sunk a little into the ground (trees deeper)."""
    return float(layout.height_at(obstacle.xy)) - (0.3 if obstacle.cls == C.TREE else 0.05)
