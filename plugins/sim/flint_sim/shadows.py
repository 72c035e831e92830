"""Cast shadows of the obstacles and the robot on the ground, computed by the simulator.

Why not pybullet's own (``getCameraImage(shadow=1)``)? The tiny renderer renders its shadow map
from a camera at ``lightDirection * lightDistance`` that always looks at the world *origin*,
with the user camera's perspective projection and image size, clamps lookups outside that
frustum to its edge, and darkens by a fixed factor of 0.8. Measured with pybullet 3.2.7
(``tests/test_shadows.py``, a pillar on a floor): 30 m from the origin the pillar casts no
shadow at all (``shadow=1`` changes no pixel there, which is what a trail 20-35 m from the
origin sees), and at the origin it darkens its shadow and most of the lit ground around it too;
in a full forest frame ``shadow=1`` dims most ground pixels uniformly with no shadow shapes, for
about 40 % more render time. No ``lightDistance`` fixes that (the map is still aimed at the
origin), so ``camera.shadows`` never asks the renderer for shadows and uses this module instead.

The obstacles and the sun are static per world, so their shadows are rasterised once into a
texel-aligned map: each obstacle part's vertices are projected along the sun ray onto the
ground plane under the obstacle, and the convex hull of the projection (exact for the convex
trunks, cones and blobs) is filled. The map is softened by a small penumbra blur. The robot
moves, so its shadow (the projection of its bounding box) is drawn per frame in image space.
Not modelled: obstacles shadowing other obstacles, and the relief's own shadows.
"""

from __future__ import annotations

import cv2
import numpy as np

from flint_sim.meshes import rotation_z
from flint_sim.robot import BASE_HEIGHT_M, FOOTPRINT_M
from flint_sim.scene import Scene, obstacle_base_z

#: Height of the Husky's body above the ground (its bounding box for the ego shadow).
ROBOT_HEIGHT_M = 0.39
#: Penumbra blur of the shadow map, in metres (the sun's disc and leaf gaps soften edges).
PENUMBRA_M = 0.08
_SHIFT = 4  # fixed-point bits for cv2's polygon filling


def sun_unit(direction: tuple[float, float, float]) -> np.ndarray:
    """Unit vector towards the sun."""
    d = np.asarray(direction, np.float64)
    return d / np.linalg.norm(d)


def ground_shadow_map(scene: Scene, sun: np.ndarray) -> np.ndarray:
    """(M, M) uint8 shadow cover per texel (255 fully shadowed), indexed like the material map."""
    layout = scene.layout
    m = layout.texels
    cover = np.zeros((m, m), np.uint8)
    if sun[2] < 0.05:
        return cover
    for obstacle in scene.obstacles:
        ground = float(layout.height_at(obstacle.xy))
        origin = np.array([*obstacle.xy, obstacle_base_z(layout, obstacle)])
        R = rotation_z(obstacle.yaw)
        for part in obstacle.parts:
            world = part.mesh.vertices @ R.T + origin
            hull = _texel_hull(_onto_ground(world, ground, sun)[:, :2], layout.size_m, m)
            cv2.fillConvexPoly(cover, hull, 255, cv2.LINE_AA, _SHIFT)
    sigma = PENUMBRA_M / layout.texel_m
    return cv2.GaussianBlur(cover, (0, 0), sigma) if sigma > 0.3 else cover


def _onto_ground(points: np.ndarray, ground_z: float, sun: np.ndarray) -> np.ndarray:
    """Points moved along the sun ray down (or up) to the plane ``z = ground_z``."""
    t = (points[:, 2] - ground_z) / sun[2]
    return points - t[:, None] * sun[None, :]


def _texel_hull(xy: np.ndarray, size_m: float, m: int) -> np.ndarray:
    """Convex hull of world points in fixed-point texel coordinates (x = column, y = row)."""
    px = (xy + size_m / 2) / (size_m / m) - 0.5
    hull = cv2.convexHull(px.astype(np.float32)).reshape(-1, 2)
    return np.round(hull * (1 << _SHIFT)).astype(np.int32)


def robot_shadow_polygon(T_world_base: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """World corners (N, 3) of the robot's shadow on the ground plane under it."""
    lx, ly = FOOTPRINT_M[0] / 2, FOOTPRINT_M[1] / 2
    box = np.array([[x, y, z] for x in (-lx, lx) for y in (-ly, ly) for z in (0.0, ROBOT_HEIGHT_M)])
    box[:, 2] -= BASE_HEIGHT_M
    world = box @ T_world_base[:3, :3].T + T_world_base[:3, 3]
    ground_z = float(T_world_base[2, 3] - BASE_HEIGHT_M)
    flat = _onto_ground(world, ground_z, sun)
    hull = cv2.convexHull(flat[:, :2].astype(np.float32)).reshape(-1, 2)
    return np.column_stack([hull, np.full(len(hull), ground_z)])


def project_polygon(
    polygon: np.ndarray, K: np.ndarray, T_world_camera: np.ndarray, near: float = 0.05
) -> np.ndarray | None:
    """Pixel polygon (N, 2) of a world polygon, clipped to the camera's near plane."""
    cam = (polygon - T_world_camera[:3, 3]) @ T_world_camera[:3, :3]
    cam = _clip_near(cam, near)
    if len(cam) < 3:
        return None
    uv = cam @ K.T
    return uv[:, :2] / uv[:, 2:3]


def _clip_near(poly: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a camera-frame polygon against the plane ``z = near``."""
    out = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        if a[2] >= near:
            out.append(a)
        if (a[2] >= near) != (b[2] >= near):
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 3)


def image_polygon_mask(shape: tuple[int, int], polygon: np.ndarray | None) -> np.ndarray:
    """(H, W) uint8 cover (0-255, anti-aliased edges) of a pixel polygon."""
    mask = np.zeros(shape, np.uint8)
    if polygon is None:
        return mask
    # pixel centres sit at integer coordinates in K (ROS convention), as in cv2's raster
    pts = np.round(np.clip(polygon, -4 * max(shape), 4 * max(shape)) * (1 << _SHIFT))
    cv2.fillPoly(mask, [pts.astype(np.int32)], 255, cv2.LINE_AA, _SHIFT)
    return mask
