"""Tall grass with height: a visual sward standing over the material map's tall-grass ground.

The material map paints tall grass flat like any ground. This module raises it: a jagged top
surface ``world.tall_grass_height_m`` above the terrain over every cell of about 0.35 m that is
tall grass texel for texel (so it never overhangs other ground), closed by vertical walls where
tall grass meets anything else. The camera sees a standing wall of grass at a trail's edge,
grass hiding the ground and the trunks behind it, the top's relief, and where the sun lights
it; the ground truth calls every pixel of it tall grass. It is visual only (no collision):
driving physics stay with the material map, as for the flat paint (the wheels slow down in it).

Pure numpy: the meshes are built here and added to pybullet by ``flint_sim.scene``, which
shows the renderer only the tiles whose bounding box reaches into the camera's view
(``tiles_in_view``, conservative: a frame is the same as with every tile shown). They are
textured with the terrain's own painted texture, so the sward keeps the colour and look its
ground was painted with; the walls carry the colour of their top edge, streaked downwards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flint_sim.config import WorldConfig
from flint_sim.meshes import Mesh
from flint_sim.noise import fbm
from flint_sim.ontology import C
from flint_sim.terrain import Layout

CELL_M = 0.35
"""Target cell of the sward's mesh (a whole number of material texels)."""
TILE_CELLS = 16
"""Cells per side of one mesh body: the unit the renderer is given or spared per frame
(``tiles_in_view``), since the tiny renderer's cost grows with every triangle it is given,
on screen or not."""
WALL_UV_DROP = 0.6
"""How far down a wall's texture runs, in cells: the bottom of a wall samples the top's
texture that far inside the sward, so a wall is streaked rather than one stretched texel."""


def cell_texels(layout: Layout) -> int:
    return max(1, round(CELL_M / layout.texel_m))


def sward_cells(layout: Layout) -> np.ndarray:
    """(N, N) bool: cells (``cell_texels`` texels a side, from the world's -x/-y corner) that are
    tall grass in every texel. Row i is y, column j is x, like the material map."""
    k = cell_texels(layout)
    n = layout.texels // k
    grass = layout.material[: n * k, : n * k] == C.TALL_GRASS
    return grass.reshape(n, k, n, k).all(axis=(1, 3))


def sward_meshes(layout: Layout, cfg: WorldConfig, rng: np.random.Generator) -> list[Mesh]:
    """The sward as meshes in world coordinates, one per tile that has tall grass.

    Empty when ``cfg.tall_grass_height_m`` is empty (flat paint, as before) or no cell is
    wholly tall grass."""
    if not cfg.tall_grass_height_m:
        return []
    low, high = cfg.tall_grass_height_m
    cells = sward_cells(layout)
    n = cells.shape[0]
    if not cells.any():
        return []
    step = cell_texels(layout) * layout.texel_m
    half = layout.size_m / 2
    g = np.arange(n + 1) * step - half
    xs, ys = np.meshgrid(g, g)
    ground = layout.height_at(np.stack([xs, ys], axis=-1))
    # clumps (fbm over a few metres) plus each vertex's own jitter: a ragged top, not a terrace
    clumps = fbm(rng, (n + 1, n + 1), 2.5 / step, octaves=3)
    jitter = rng.uniform(-1.0, 1.0, (n + 1, n + 1))
    share = np.clip(0.5 + 0.3 * clumps + 0.3 * jitter, 0.0, 1.0)
    top = ground + low + (high - low) * share
    dzdy, dzdx = np.gradient(top, step)
    normals = np.stack([-dzdx, -dzdy, np.ones_like(top)], axis=-1)
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    # the terrain texture: column 0 at the world's +x edge, row 0 at its -y edge (texture.py);
    # a mesh's v counts from the image's last row (the sward's colours match the ground's
    # painted texels only so: checked by plugins/sim/tests/test_grass.py)
    u = 1.0 - (xs + half) / layout.size_m
    v = 1.0 - (ys + half) / layout.size_m
    uv = np.stack([u, v], axis=-1)
    corners = _Corners(xs, ys, ground, top, normals, uv, step / layout.size_m)
    meshes = []
    for i0 in range(0, n, TILE_CELLS):
        for j0 in range(0, n, TILE_CELLS):
            tile = np.zeros_like(cells)
            tile[i0 : i0 + TILE_CELLS, j0 : j0 + TILE_CELLS] = True
            if (cells & tile).any():
                meshes.append(_tile_mesh(cells, cells & tile, corners))
    return meshes


@dataclass
class _Corners:
    """Per grid corner (N+1, N+1): world x, y, ground and top heights, top normals, uvs; and
    one cell's side in uv units."""

    xs: np.ndarray
    ys: np.ndarray
    ground: np.ndarray
    top: np.ndarray
    normals: np.ndarray
    uv: np.ndarray
    uv_cell: float


# Each wall: (neighbour offset (di, dj), its two corners as offsets from the cell's (i, j)
# corner, ordered so the quad faces outwards, and the outward normal).
_WALLS = (
    ((-1, 0), ((0, 0), (0, 1)), (0.0, -1.0)),  # -y side, corners a -> b
    ((1, 0), ((1, 1), (1, 0)), (0.0, 1.0)),  # +y side, c -> d
    ((0, -1), ((1, 0), (0, 0)), (-1.0, 0.0)),  # -x side, d -> a
    ((0, 1), ((0, 1), (1, 1)), (1.0, 0.0)),  # +x side, b -> c
)


def _tile_mesh(cells: np.ndarray, mine: np.ndarray, c: _Corners) -> Mesh:
    n = cells.shape[0]
    ci, cj = np.nonzero(mine)
    # top: the tile's cells' corners, shared, two counter-clockwise triangles per cell
    used = np.zeros((n + 1, n + 1), bool)
    for di, dj in ((0, 0), (0, 1), (1, 0), (1, 1)):
        used[ci + di, cj + dj] = True
    vi, vj = np.nonzero(used)
    index = np.full((n + 1, n + 1), -1, np.int64)
    index[vi, vj] = np.arange(len(vi))
    verts = [np.stack([c.xs[vi, vj], c.ys[vi, vj], c.top[vi, vj]], axis=-1)]
    norms = [c.normals[vi, vj]]
    uvs = [c.uv[vi, vj]]
    a, b = index[ci, cj], index[ci, cj + 1]
    cc, d = index[ci + 1, cj + 1], index[ci + 1, cj]
    faces = [np.stack([a, b, cc], -1), np.stack([a, cc, d], -1)]
    count = len(vi)
    padded = np.pad(cells, 1)
    for (di, dj), ((ai, aj), (bi, bj)), (nx, ny) in _WALLS:
        edge = ~padded[ci + 1 + di, cj + 1 + dj]
        if not edge.any():
            continue
        wi, wj = ci[edge], cj[edge]
        p, q = (wi + ai, wj + aj), (wi + bi, wj + bj)
        m = len(wi)
        # four vertices per wall: bottom p, bottom q, top q, top p (counter-clockwise outside)
        xy = [(c.xs[p], c.ys[p]), (c.xs[q], c.ys[q]), (c.xs[q], c.ys[q]), (c.xs[p], c.ys[p])]
        z = [c.ground[p], c.ground[q], c.top[q], c.top[p]]
        inward = np.array([-nx, -ny]) * c.uv_cell * WALL_UV_DROP
        inward_uv = -inward  # u and v both run against the world's x and y
        uv_of = [c.uv[p] + inward_uv, c.uv[q] + inward_uv, c.uv[q], c.uv[p]]
        for k in range(4):
            verts.append(np.stack([xy[k][0], xy[k][1], z[k]], axis=-1))
            norms.append(np.broadcast_to([nx, ny, 0.0], (m, 3)))
            uvs.append(uv_of[k])
        base = count + np.arange(m)
        q0, q1, q2, q3 = base, base + m, base + 2 * m, base + 3 * m
        faces += [np.stack([q0, q1, q2], -1), np.stack([q0, q2, q3], -1)]
        count += 4 * m
    return Mesh(
        np.concatenate(verts).astype(np.float64),
        np.concatenate(faces).astype(np.int64),
        np.concatenate(norms).astype(np.float64),
        np.concatenate(uvs).astype(np.float64),
    )


def tile_boxes(meshes: list[Mesh]) -> np.ndarray:
    """(T, 2, 3) axis-aligned bounds (min, max) of each tile's vertices."""
    return np.array([[m.vertices.min(axis=0), m.vertices.max(axis=0)] for m in meshes])


_BOX_CORNERS = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], bool)
"""A box's eight corners: which of its axes take the box's maximum."""


def tiles_in_view(
    boxes: np.ndarray, T_wc: np.ndarray, K: np.ndarray, width: int, height: int, near: float
) -> np.ndarray:
    """(T,) bool: tiles whose bounding box may show in the image of an optical-frame camera at
    ``T_wc`` (never a false "hidden": a box reaching behind the near plane counts as seen)."""
    if len(boxes) == 0:
        return np.zeros(0, bool)
    lo, hi = boxes[:, 0], boxes[:, 1]
    corners = np.where(_BOX_CORNERS[None], hi[:, None], lo[:, None])  # (T, 8, 3)
    cam = (corners - T_wc[:3, 3]) @ T_wc[:3, :3]
    z = cam[..., 2]
    front = z > near
    zs = np.where(front, z, 1.0)
    u = K[0, 0] * cam[..., 0] / zs + K[0, 2]
    v = K[1, 1] * cam[..., 1] / zs + K[1, 2]
    overlap = (
        (u.max(axis=1) >= 0)
        & (u.min(axis=1) <= width)
        & (v.max(axis=1) >= 0)
        & (v.min(axis=1) <= height)
    )
    return front.any(axis=1) & (~front.all(axis=1) | overlap)
