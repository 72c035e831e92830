"""The forward pinhole camera: intrinsics, mounting, pybullet matrices and per-pixel rays.

pybullet renders from OpenGL matrices; the recorded ``CameraInfo`` is a ROS pinhole ``K``. Both
come from this module, the projection matrix being derived *from* K (pixel centres at integer
coordinates, as in ROS), so the K in the bag is exactly the one that rendered the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flint.core.types import CameraModel
from flint_sim.config import CameraConfig
from flint_sim.noise import draw

#: Optical frame (x right, y down, z forward) to OpenGL camera frame (x right, y up, z back).
OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def intrinsics(cfg: CameraConfig) -> CameraModel:
    """Square pixels, principal point at the image centre, horizontal FOV ``hfov_deg``."""
    return CameraModel.from_fov(cfg.width, cfg.height, cfg.hfov_deg)


def mount(
    cfg: CameraConfig,
    base_height_m: float,
    height_m: float | None = None,
    pitch_deg: float | None = None,
) -> np.ndarray:
    """T_base_camera: optical frame pitched down ``pitch_deg``, ``height_m`` above the ground.

    ``base_height_m`` is the height of base_link above flat ground when the robot rests on it;
    ``height_m`` / ``pitch_deg`` override the config's (a log's drawn mounting, see
    :func:`draw_mounting`).
    """
    height = cfg.height_m if height_m is None else height_m
    pitch = np.radians(cfg.pitch_deg if pitch_deg is None else pitch_deg)
    # optical axes expressed in base_link (x forward, y left, z up), then pitched down about y
    R_level = np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]])
    c, s = np.cos(pitch), np.sin(pitch)
    R_pitch = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    T = np.eye(4)
    T[:3, :3] = R_pitch @ R_level
    T[:3, 3] = [cfg.x_m, 0.0, height - base_height_m]
    return T


def draw_mounting(cfg: CameraConfig, rng: np.random.Generator) -> tuple[float, float]:
    """(height_m, pitch_deg) of one log: drawn from the config's ranges, exact where empty.

    Logs differ in mounting as real robots do, so the image row of a given ground distance
    (the horizon, the trail's vanishing point) is not a fixed cue for traversability.
    """
    h, p = cfg.height_range_m, cfg.pitch_range_deg
    height = draw(rng, h, "camera.height_range_m") if h else cfg.height_m
    pitch = draw(rng, p, "camera.pitch_range_deg") if p else cfg.pitch_deg
    return height, pitch


#: pybullet's tiny renderer samples image pixel (u, v) at window coordinate (u, H - 1 - v), not
#: at the pixel centre (u + 0.5, H - 0.5 - v) OpenGL uses: half a pixel right and up.
TINY_RENDERER_SAMPLE_OFFSET = 0.5


def projection_matrix(
    camera: CameraModel, near: float, far: float, sample_offset: float = TINY_RENDERER_SAMPLE_OFFSET
) -> list[float]:
    """Column-major OpenGL projection whose image is exactly the pinhole ``camera.K``.

    K's pixel ``(u, v)`` (centre of pixel 0 at 0, as in ROS) is sampled by the renderer at window
    x ``u + 0.5 - sample_offset``; the principal-point terms absorb that offset, so the K in the
    bag is the K that rendered the image (0.0 gives the textbook OpenGL matrix).
    """
    K, w, h = camera.K, camera.width, camera.height
    P = np.zeros((4, 4))
    P[0, 0] = 2 * K[0, 0] / w
    P[0, 1] = -2 * K[0, 1] / w
    P[0, 2] = 1 - 2 * (K[0, 2] + 0.5 - sample_offset) / w
    P[1, 1] = 2 * K[1, 1] / h
    P[1, 2] = 2 * (K[1, 2] + 0.5 + sample_offset) / h - 1
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2 * far * near / (far - near)
    P[3, 2] = -1.0
    return [float(v) for v in P.T.reshape(-1)]


def view_matrix(T_world_camera: np.ndarray) -> list[float]:
    """Column-major OpenGL view matrix of an optical-frame camera pose."""
    T_world_gl = T_world_camera @ OPTICAL_TO_GL
    return [float(v) for v in np.linalg.inv(T_world_gl).T.reshape(-1)]


def linear_depth(depth_buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """Metric z-depth along the optical axis from pybullet's non-linear depth buffer."""
    d = np.asarray(depth_buffer, dtype=np.float64)
    return far * near / (far - (far - near) * d)


@dataclass(frozen=True)
class PixelRays:
    """Unit-z rays ``K^-1 [u, v, 1]`` of every pixel centre, ``(H, W, 3)`` in the optical frame."""

    rays: np.ndarray

    @classmethod
    def of(cls, camera: CameraModel) -> PixelRays:
        u, v = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
        pix = np.stack([u, v, np.ones_like(u)], axis=-1).astype(np.float64)
        return cls((pix @ np.linalg.inv(camera.K).T).astype(np.float32))

    def back_project(self, depth_m: np.ndarray, T_world_camera: np.ndarray) -> np.ndarray:
        """World points ``(H, W, 3)`` of a z-depth image."""
        pts = self.rays * depth_m[..., None]
        return pts @ T_world_camera[:3, :3].T + T_world_camera[:3, 3]

    def elevation(self, T_world_camera: np.ndarray) -> np.ndarray:
        """Sine of each pixel ray's elevation above the horizon ``(H, W)``."""
        d = self.rays @ T_world_camera[:3, :3].T
        return d[..., 2] / np.linalg.norm(d, axis=-1)
