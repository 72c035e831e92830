"""Rendering one camera frame and its per-pixel ground truth.

The tiny renderer gives RGB, z-buffer and a body-id mask in one call. Obstacle pixels take the
class and instance of their body; terrain pixels are back-projected through their depth to the
ground and take the material under that point, from the same material map the texture was
painted from. Pixels that hit nothing are sky and get a gradient by ray elevation.

On top of the renderer's colours a frame of a drive (:meth:`CameraRig.render` with ``t_s``)
gets what makes colour less of an answer: cast shadows (``flint_sim.shadows``), water that
mirrors the sky and mud that glints, filtering of distant texels, and the camera's exposure,
white balance, motion blur and noise (``flint_sim.photometry``). Only RGB changes; the labels
are computed before and never filtered.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
import pybullet as p

from flint.core.types import CameraModel
from flint_sim.camera import (
    PixelRays,
    draw_mounting,
    intrinsics,
    linear_depth,
    mount,
    projection_matrix,
    view_matrix,
)
from flint_sim.config import CameraConfig, WorldConfig
from flint_sim.grass import tiles_in_view
from flint_sim.noise import draw
from flint_sim.ontology import CLASSES, C, by_name, traversable_of
from flint_sim.photometry import (
    Photometry,
    add_noise,
    apply_gains,
    filter_texels,
    lerp,
    motion_blur,
    to_uint8,
)
from flint_sim.robot import BASE_HEIGHT_M
from flint_sim.scene import Scene
from flint_sim.shadows import (
    ground_shadow_map,
    image_polygon_mask,
    project_polygon,
    robot_shadow_polygon,
    sun_unit,
)

#: Child of the world's seed sequence that drives the camera (the simulation uses 0-3).
CAMERA_STREAM = 4
#: Reflectance of water at normal incidence (Schlick's Fresnel approximation).
FRESNEL_F0 = 0.02
#: Width of the sun glint lobe on wet ground (cosine power: low = broad sheen).
GLINT_POWER = 8.0


@dataclass(frozen=True)
class Lighting:
    """Tiny-renderer light: direction towards the sun, colour and shading coefficients."""

    direction: tuple[float, float, float]
    colour: tuple[float, float, float]
    ambient: float = 0.6
    diffuse: float = 0.45
    specular: float = 0.03

    def direct_share(self) -> float:
        """Share of flat, sunlit ground's brightness that the sun adds over the ambient light,
        by the tiny renderer's own shading (``ambient + min(diffuse * n.l, 1 - ambient)``):
        what a shadow takes away."""
        sun_z = max(float(sun_unit(self.direction)[2]), 0.0)
        lit = self.ambient + min(self.diffuse * sun_z, max(1.0 - self.ambient, 0.0))
        return 1.0 - self.ambient / lit if lit > 0 else 0.0


@dataclass
class Rendered:
    """One frame: RGB ``(H, W, 3)`` uint8 and ground truth of the same size."""

    rgb: np.ndarray
    semantic: np.ndarray
    """(H, W) uint8 class ids (``flint_sim.ontology.C``)."""
    instance: np.ndarray
    """(H, W) uint16: obstacle instances from 1, ground regions above them, 0 for sky and ego."""
    traversable: np.ndarray
    """(H, W) uint8: 1 traversable, 0 not, 255 ignore."""
    depth_m: np.ndarray
    """(H, W) float32 z-depth along the optical axis; inf where the ray hit nothing."""
    T_world_camera: np.ndarray


@dataclass(frozen=True)
class Shot:
    """What the tiny renderer is asked for one frame (picklable: a render process takes it)."""

    T_wc: np.ndarray
    """Camera pose in the world (optical frame)."""
    light: Lighting
    sward: np.ndarray | None
    """Which tall-grass sward tiles are in view (None: the world has no sward)."""


@dataclass
class RawFrame:
    """The tiny renderer's buffers of one frame, ``(H, W, …)``."""

    rgba: np.ndarray
    """uint8 colour with alpha."""
    zbuf: np.ndarray
    """The renderer's non-linear depth buffer."""
    seg: np.ndarray
    """int32 body id per pixel, -1 where nothing was hit."""


@dataclass
class _Buffers:
    """Per-frame intermediate images shared by the labelling and shading steps."""

    seg: np.ndarray
    sky: np.ndarray
    depth: np.ndarray
    dirs: np.ndarray
    """(H, W, 3) float32 world-frame ray of each pixel (unit optical z)."""
    elevation: np.ndarray
    """(H, W) float32 sine of each ray's elevation above the horizon."""
    ground: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    texel: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(H, W) flat material-map index under each pixel (valid where ``ground``)."""


def camera_streams(
    seed: np.random.SeedSequence | None,
) -> tuple[np.random.Generator, np.random.Generator]:
    """(per-log, per-frame) generators of the camera, from child :data:`CAMERA_STREAM` of the
    world's seed sequence: independent of the layout, scene, driver and light streams, so the
    camera's draws never reshuffle the world (and vice versa)."""
    base = seed if seed is not None else np.random.SeedSequence(0)
    child = np.random.SeedSequence(
        base.entropy, spawn_key=(*base.spawn_key, CAMERA_STREAM), pool_size=base.pool_size
    )
    log, frame = child.spawn(2)
    return np.random.default_rng(log), np.random.default_rng(frame)


def log_mounting(cfg: CameraConfig, seed: np.random.SeedSequence) -> tuple[float, float]:
    """(height_m, pitch_deg) the camera of the log with world seed sequence ``seed`` draws:
    what its ``CameraRig.T_base_camera`` and the bag's ``/tf_static`` say."""
    return draw_mounting(cfg, camera_streams(seed)[0])


def _material_lut(world: WorldConfig, attribute: str) -> np.ndarray:
    lut = np.zeros(len(CLASSES), np.float32)
    for name, style in world.palette.items():
        lut[by_name(name).id] = getattr(style, attribute)
    return lut


def _sky_lut(world: WorldConfig) -> np.ndarray:
    """(1, 256, 3) float32 sky colour by ``clip(elevation / 0.6, 0, 1)`` in 256 steps."""
    horizon = np.asarray(world.sky_horizon, np.float32)
    zenith = np.asarray(world.sky_zenith, np.float32)
    t = (np.arange(256, dtype=np.float32) / np.float32(255.0)) ** np.float32(0.7)
    return (horizon * (1 - t[:, None]) + zenith * t[:, None])[None].astype(np.float32)


class CameraRig:
    """The mounted camera of one robot in one scene: renders frames with ground truth.

    ``seed`` is the world's seed sequence: the camera draws its mounting (height and pitch
    within the configured ranges, recorded as ``T_base_camera``), its per-log photometry and
    its per-frame noise from its own child stream of it.
    """

    def __init__(
        self,
        cfg: CameraConfig,
        scene: Scene,
        world: WorldConfig,
        ego_body: int,
        seed: np.random.SeedSequence | None = None,
    ) -> None:
        self.cfg, self.scene, self.world, self.ego_body = cfg, scene, world, ego_body
        log_rng, self._frame_rng = camera_streams(seed)
        self.height_m, self.pitch_deg = draw_mounting(cfg, log_rng)
        """This log's camera height above flat ground and downward pitch (as recorded)."""
        self.photometry = Photometry.draw(cfg, log_rng)
        self.model: CameraModel = intrinsics(cfg)
        self.T_base_camera = mount(cfg, BASE_HEIGHT_M, self.height_m, self.pitch_deg)
        self._projection = projection_matrix(self.model, cfg.near_m, cfg.far_m)
        self._rays = PixelRays.of(self.model)
        self._ray_norm = np.linalg.norm(self._rays.rays, axis=-1)
        self._sky = _sky_lut(world)
        horizon = np.asarray(world.sky_horizon, np.float32)
        self._horizon_img = np.broadcast_to(horizon, (cfg.height, cfg.width, 3)).copy()
        self._reflect = _material_lut(world, "reflect")
        self._sheen = _material_lut(world, "sheen")
        self._cover: tuple[tuple[float, ...], np.ndarray] | None = None
        K = self.model.K
        self._horizon_row = float(K[1, 2] - K[1, 1] * np.tan(np.radians(self.pitch_deg)))

    def render(
        self,
        T_world_base: np.ndarray,
        light: Lighting,
        *,
        t_s: float | None = None,
        speed_mps: float = 0.0,
        yaw_rate: float = 0.0,
    ) -> Rendered:
        """Render the view from ``T_world_base`` and label every pixel.

        With ``t_s`` (sim time; ``speed_mps``, ``yaw_rate``: the robot's body twist) the frame
        gets shadows, wet reflections, texel filtering and the camera's photometrics as
        configured. Without it, the renderer's colours with sky and haze only: the image the
        texture and geometry checks compare against.

        The same as :meth:`develop` of :meth:`shoot` of :meth:`shot`: a render process
        (``flint_sim.render_process``) shoots in another process and this one develops.
        """
        shot = self.shot(T_world_base, light)
        return self.develop(
            self.shoot(shot), shot, T_world_base, t_s=t_s, speed_mps=speed_mps, yaw_rate=yaw_rate
        )

    def shot(self, T_world_base: np.ndarray, light: Lighting) -> Shot:
        """What the tiny renderer is asked for the view from ``T_world_base``."""
        return self._shot(T_world_base @ self.T_base_camera, light)

    def _raw(self, T_wc: np.ndarray, light: Lighting) -> tuple[np.ndarray, _Buffers]:
        """The renderer's float32 RGB and the buffers of the view from camera pose ``T_wc``,
        shot in this process."""
        return self._buffers(self.shoot(self._shot(T_wc, light)), T_wc)

    def _shot(self, T_wc: np.ndarray, light: Lighting) -> Shot:
        sward = None
        if self.scene.grass_bodies:
            m = self.model
            sward = tiles_in_view(
                self.scene.grass_boxes, T_wc, m.K, m.width, m.height, self.cfg.near_m
            )
        return Shot(T_wc, light, sward)

    def shoot(self, shot: Shot) -> RawFrame:
        """The tiny renderer's image of ``shot`` in this rig's scene (where the robot stands
        now).

        ``shadow=0`` always: the renderer's shadow map does not cover this world (see
        ``flint_sim.shadows``), ``camera.shadows`` casts the simulator's own.
        """
        if shot.sward is not None:
            self.scene.show_sward(shot.sward)
        light = shot.light
        _, _, rgba, zbuf, seg = p.getCameraImage(
            self.model.width,
            self.model.height,
            view_matrix(shot.T_wc),
            self._projection,
            lightDirection=list(light.direction),
            lightColor=list(light.colour),
            lightAmbientCoeff=light.ambient,
            lightDiffuseCoeff=light.diffuse,
            lightSpecularCoeff=light.specular,
            shadow=0,
            renderer=p.ER_TINY_RENDERER,
            physicsClientId=self.scene.client,
        )
        h, w = self.model.height, self.model.width
        return RawFrame(
            np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4),
            np.asarray(zbuf).reshape(h, w),
            np.asarray(seg).reshape(h, w),
        )

    def develop(
        self,
        raw: RawFrame,
        shot: Shot,
        T_world_base: np.ndarray,
        *,
        t_s: float | None = None,
        speed_mps: float = 0.0,
        yaw_rate: float = 0.0,
    ) -> Rendered:
        """The frame and its labels from the renderer's ``raw`` image of ``shot`` (see
        :meth:`render`). Frames must be developed in time order: each draws its sensor noise."""
        T_wc, light = shot.T_wc, shot.light
        rgb, b = self._buffers(raw, T_wc)
        semantic, instance = self._labels(b, T_wc)
        if t_s is not None:
            rgb = self._light_effects(rgb, b, semantic, light, T_world_base, T_wc)
        rgb = self._shade(rgb, b)
        if t_s is not None:
            rgb = self._camera_effects(rgb, b, t_s, speed_mps, yaw_rate)
        traversable = traversable_of(semantic)
        return Rendered(to_uint8(rgb), semantic, instance, traversable, b.depth, T_wc)

    def _buffers(self, raw: RawFrame, T_wc: np.ndarray) -> tuple[np.ndarray, _Buffers]:
        """The renderer's float32 RGB and the buffers labelling and shading need."""
        seg = raw.seg
        sky = seg < 0
        depth = linear_depth(raw.zbuf, self.cfg.near_m, self.cfg.far_m)
        depth = np.where(sky, np.float32(np.inf), depth.astype(np.float32))
        dirs = self._rays.rays @ T_wc[:3, :3].T.astype(np.float32)
        elevation = dirs[..., 2] / self._ray_norm
        rgb = raw.rgba[..., :3].astype(np.float32)
        return rgb, _Buffers(seg, sky, depth, dirs, elevation)

    def _labels(self, b: _Buffers, T_wc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        scene, layout = self.scene, self.scene.layout
        seg, sky = b.seg, b.sky
        body = np.where(sky, 0, seg)
        semantic = scene.body_class[body]
        instance = scene.body_instance[body]
        terrain = seg == scene.terrain
        # the tall-grass sward is ground too: shadows, texel filtering and region ids as the
        # ground under it (its class is tall grass whatever texel its side wall stands on)
        b.ground = ground = terrain | ((semantic == C.TALL_GRASS) & ~sky)
        finite = np.where(ground, b.depth, np.float32(0.0))
        b.texel = flat = self._texel_under(b.dirs, finite, T_wc)
        semantic = np.where(terrain, layout.material.ravel()[flat], semantic)
        region = layout.region.ravel()[flat].astype(np.uint16) + np.uint16(scene.instance_offset)
        instance = np.where(ground, region, instance)
        ego = seg == self.ego_body
        semantic = np.where(sky, np.uint8(C.SKY), np.where(ego, np.uint8(C.EGO), semantic))
        instance = np.where(sky | ego, np.uint16(0), instance)
        return semantic.astype(np.uint8), instance.astype(np.uint16)

    def _texel_under(self, dirs: np.ndarray, depth: np.ndarray, T_wc: np.ndarray) -> np.ndarray:
        """Flat material-map index of the ground point each ray reaches at ``depth`` (the same
        floor-and-clip as ``Layout.texel_index``, per axis in float32: a fifth of its time)."""
        layout = self.scene.layout
        m, half, scale = (
            layout.texels,
            np.float32(layout.size_m / 2),
            np.float32(1 / layout.texel_m),
        )
        idx = []
        for axis in (1, 0):
            world = dirs[..., axis] * depth + np.float32(T_wc[axis, 3])
            idx.append(np.clip(np.floor((world + half) * scale), 0, m - 1).astype(np.int64))
        return idx[0] * m + idx[1]

    def _shade(self, rgb: np.ndarray, b: _Buffers) -> np.ndarray:
        """Sky gradient where nothing was hit; distance haze towards the horizon colour elsewhere."""
        fog = np.float32(self.world.haze) * (1 - np.exp(-b.depth / np.float32(60.0)))
        lit = lerp(rgb, self._horizon_img, fog)
        np.copyto(lit, self._sky_colour(b.elevation), where=b.sky[..., None])
        return lit

    def _sky_colour(self, elevation: np.ndarray) -> np.ndarray:
        """(…, 3) sky colour at ``|elevation|``: above the horizon the sky, below it (seen in a
        mirror) the same sky reflected."""
        index = (np.clip(np.abs(elevation) / np.float32(0.6), 0, 1) * 255 + 0.5).astype(np.uint8)
        flat = index.reshape(1, -1)
        colour = cv2.LUT(cv2.merge([flat, flat, flat]), self._sky)
        return colour.reshape(*elevation.shape, 3)

    def _light_effects(
        self,
        rgb: np.ndarray,
        b: _Buffers,
        semantic: np.ndarray,
        light: Lighting,
        T_world_base: np.ndarray,
        T_wc: np.ndarray,
    ) -> np.ndarray:
        if self.cfg.shadows:
            rgb = self._cast_shadows(rgb, b, light, T_world_base, T_wc)
        if self.cfg.wet_reflections:
            self._wet(rgb, b, semantic, light)
        return rgb

    def _ground_cover(self, sun: np.ndarray) -> np.ndarray:
        """The obstacles' shadow map for this sun (built on first use, the sun is per world)."""
        key = tuple(float(v) for v in sun)
        if self._cover is None or self._cover[0] != key:
            self._cover = (key, ground_shadow_map(self.scene, sun).ravel())
        return self._cover[1]

    def _cast_shadows(
        self,
        rgb: np.ndarray,
        b: _Buffers,
        light: Lighting,
        T_world_base: np.ndarray,
        T_wc: np.ndarray,
    ) -> np.ndarray:
        """Darken ground in the obstacles' and the robot's shadow (and the robot under a tree)
        by the share of the light the sun adds."""
        darkening = light.direct_share() * self.cfg.shadow_strength
        if darkening <= 0:
            return rgb
        sun = sun_unit(light.direction)
        cover = self._ground_cover(sun)
        shade = np.where(b.ground, cover[b.texel], np.uint8(0))
        polygon = project_polygon(robot_shadow_polygon(T_world_base, sun), self.model.K, T_wc)
        ego = image_polygon_mask(shade.shape, polygon)
        shade = np.maximum(shade, np.where(b.ground, ego, np.uint8(0)))
        iy, ix = self.scene.layout.texel_index(T_world_base[:2, 3])
        under = cover[int(iy) * self.scene.layout.texels + int(ix)]
        shade[b.seg == self.ego_body] = under
        factor = 1 - shade.astype(np.float32) * np.float32(darkening / 255.0)
        return cv2.multiply(rgb, cv2.merge([factor, factor, factor]))

    def _wet(self, rgb: np.ndarray, b: _Buffers, semantic: np.ndarray, light: Lighting) -> None:
        """Water and wet mud, in place: the sky mirrored by a Fresnel weight (strong at grazing
        angles, where puddles look like sky) plus a broad glint towards the sun."""
        idx = np.flatnonzero(self._reflect[semantic] > 0)
        if idx.size == 0:
            return
        cls = semantic.ravel()[idx]
        down = np.clip(-b.elevation.ravel()[idx], 0, 1)
        fresnel = FRESNEL_F0 + (1 - FRESNEL_F0) * (1 - down) ** 5
        weight = (self._reflect[cls] * fresnel)[:, None]
        sky = self._sky_colour(down)
        pixels = rgb.reshape(-1, 3)
        mirrored = pixels[idx] * (1 - weight) + sky * weight
        d = b.dirs.reshape(-1, 3)[idx]
        s = sun_unit(light.direction).astype(np.float32)
        cos = (d[:, 0] * s[0] + d[:, 1] * s[1] - d[:, 2] * s[2]) / self._ray_norm.ravel()[idx]
        glint = np.clip(cos, 0, 1) ** GLINT_POWER * self._sheen[cls] * 255 * light.diffuse
        pixels[idx] = mirrored + glint[:, None] * np.asarray(light.colour, np.float32)

    def _camera_effects(
        self, rgb: np.ndarray, b: _Buffers, t_s: float, speed_mps: float, yaw_rate: float
    ) -> np.ndarray:
        cfg = self.cfg
        rgb = filter_texels(rgb, b.depth, b.ground, cfg.texture_filter)
        if not cfg.photometrics:
            return rgb
        rgb = apply_gains(rgb, self.photometry.gains(cfg, t_s))
        rgb = motion_blur(rgb, cfg, (speed_mps, yaw_rate, self.height_m), self._horizon_row)
        return add_noise(rgb, cfg, self.photometry.noise_bank, self._frame_rng)


def sun_lighting(world: WorldConfig, rng: np.random.Generator) -> tuple[Lighting, float]:
    """A per-world sun (azimuth, elevation) and a random phase for slow cloud-like changes."""
    az = rng.uniform(0, 2 * np.pi)
    el = np.radians(draw(rng, world.sun_elevation_deg))
    direction = (float(np.cos(el) * np.cos(az)), float(np.cos(el) * np.sin(az)), float(np.sin(el)))
    r, g, b = world.light_colour
    return Lighting(direction, (float(r), float(g), float(b))), float(rng.uniform(0, 2 * np.pi))


def lighting_at(base: Lighting, phase: float, t_s: float) -> Lighting:
    """The light at sim time ``t_s``: diffuse and ambient drift like passing clouds."""
    k = 0.85 + 0.15 * np.sin(2 * np.pi * t_s / 45.0 + phase) * np.sin(2 * np.pi * t_s / 17.0)
    return Lighting(
        base.direction, base.colour, base.ambient * (0.9 + 0.1 * k), base.diffuse * k, base.specular
    )
