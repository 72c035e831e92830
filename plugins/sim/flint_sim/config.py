"""Structured configs of the simulator: worlds (biomes), camera, physics, driver and commands.

The Hydra yaml files in ``flint_sim/conf`` only override these defaults; every command merges
its composed config onto the dataclass, so a misspelled key is an error, not a silent default.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from typing import Any, TypeVar

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from flint.core.errors import ConfigError
from flint.core.registry import omegaconf_error


@dataclass
class MaterialStyle:
    """How one ground material is painted into the terrain texture."""

    rgb: list[int] = field(default_factory=lambda: [128, 128, 128])
    """Base colour (RGB)."""
    jitter: float = 0.12
    """Relative low-frequency colour variation (patches a few metres wide)."""
    grain: float = 0.10
    """Relative texel-scale grain (gravel speckle, grass blades)."""
    hue_shift: list[int] = field(default_factory=lambda: [20, 15, -10])
    """RGB offset blended in by a second noise field, so patches differ in hue, not only in value."""
    streaks: float = 0.0
    """Amplitude of elongated streaks (grass blades bending in one direction)."""
    world_hsv_jitter: list[float] = field(default_factory=lambda: [10.0, 0.2, 0.15])
    """Per-world draw of this material's colour around ``rgb``: hue (± degrees), saturation and
    value (± relative), so one biome's mud is not one colour in every seed."""
    looks: int = 3
    """Distinct looks of the material within one world (colour, detail photo, detail scale),
    assigned per ground region and per patch, so colour alone does not name the class."""
    look_hsv_jitter: list[float] = field(default_factory=lambda: [6.0, 0.18, 0.18])
    """Hue (± degrees), saturation and value (± relative) of each look around the world colour."""
    lookalikes: list[str] = field(default_factory=list)
    """Other materials whose colour a look may borrow (mud that looks like trail dirt)."""
    lookalike_prob: float = 0.3
    """Chance that a look borrows (60-90 %) the colour of one of ``lookalikes``."""
    detail: list[str] = field(default_factory=lambda: ["noise", "gravel"])
    """Luminance detail sources a look draws one of: the scikit-image photos ``grass``,
    ``gravel``, ``brick``, or ``noise`` (procedural speckle only)."""
    detail_strength: float = 0.22
    """Relative luminance amplitude of the detail photo (it multiplies the painted colour)."""
    detail_scale: list[float] = field(default_factory=lambda: [0.5, 1.2])
    """Range of the detail photo's scale (photo pixels per texel) drawn per look."""
    look_patch_m: float = 8.0
    """Size of the noise patches that split large regions of the material between looks."""
    reflect: float = 0.0
    """Sky reflection (Fresnel-weighted by view angle, applied in the camera): water mirrors
    the sky, wet mud a little (0: none, 1: a perfect mirror at grazing angles)."""
    sheen: float = 0.0
    """Strength of the sun glint where the mirrored view ray meets the sun (wet mud)."""


def _palette() -> dict[str, MaterialStyle]:
    return {
        "dirt_trail": MaterialStyle([128, 96, 64], 0.10, 0.12),
        "dirt_road": MaterialStyle([178, 150, 112], 0.07, 0.06),
        "short_grass": MaterialStyle([84, 124, 52], 0.14, 0.14, [30, 20, -5], 0.1),
        "gravel": MaterialStyle([146, 140, 128], 0.08, 0.30, [10, 5, 0]),
        "mud": MaterialStyle([74, 56, 38], 0.10, 0.05, [-10, -8, -5]),
        "water": MaterialStyle([70, 92, 104], 0.06, 0.03, [10, 20, 30]),
        "tall_grass": MaterialStyle([138, 146, 70], 0.16, 0.22, [30, 20, -15], 0.35),
        "leaf_litter": MaterialStyle([70, 50, 32], 0.14, 0.28, [24, 10, -6], 0.05),
        "sparse_grass": MaterialStyle([118, 140, 64], 0.14, 0.20, [26, 18, -10], 0.25),
        "rubble": MaterialStyle([140, 134, 122], 0.08, 0.36, [10, 6, 0]),
    }


@dataclass
class ObjectPalette:
    """Colours (RGB) of the obstacles of a biome."""

    trunk: list[int] = field(default_factory=lambda: [92, 70, 50])
    leaves: list[int] = field(default_factory=lambda: [50, 96, 40])
    conifer: list[int] = field(default_factory=lambda: [34, 70, 42])
    bush: list[int] = field(default_factory=lambda: [62, 102, 44])
    rock: list[int] = field(default_factory=lambda: [128, 124, 118])
    log: list[int] = field(default_factory=lambda: [104, 80, 58])
    jitter: float = 0.15
    """Relative per-object colour variation."""
    world_hsv_jitter: list[float] = field(default_factory=lambda: [8.0, 0.15, 0.15])
    """Per-world draw of every obstacle colour around this palette: hue (± degrees),
    saturation and value (± relative), so a biome's foliage differs from seed to seed."""


@dataclass
class TrailConfig:
    """The closed loop the demonstrator drives: a dirt trail with stretches of dirt road."""

    radius_m: float = 32.0
    """Mean radius of the loop."""
    wobble: float = 0.2
    """Relative radius variation around the loop (bends)."""
    half_width_m: float = 1.3
    """Half width of the trail surface."""
    road_half_width_m: float = 2.0
    """Half width where the loop is a smooth dirt road."""
    road_fraction: float = 0.3
    """Fraction of the loop that is dirt road."""
    material: str = "dirt_trail"
    """Surface of the trail stretches (a traversable ground material)."""
    verge_m: float = 1.0
    """Width of the traversable verge on each side (keeps hazards off the trail's edge)."""
    verge_material: str = "short_grass"
    """Material of the verge."""
    edge_noise_m: float = 0.15
    """Amplitude of the ragged trail edge."""
    half_width_range_m: list[float] = field(default_factory=lambda: [0.75, 1.6])
    """Per-log range the trail's half width is drawn from (narrow single tracks to wide
    trails); empty = always ``half_width_m``."""
    wobble_range: list[float] = field(default_factory=lambda: [0.1, 0.35])
    """Per-log range of ``wobble`` (gentle to tight bends); empty = always ``wobble``."""


@dataclass
class WorldConfig:
    """One biome: terrain, ground materials, hazards, obstacles, sky and light."""

    name: str = "forest"
    """Biome name, recorded in the bag metadata."""
    size_m: float = 110.0
    """Side of the square world."""
    terrain_cells: int = 128
    """Heightfield cells per side (relief resolution; rendering cost grows with it)."""
    texture_px: int = 2048
    """Material-map and texture resolution per side (ground-truth resolution)."""
    relief_m: float = 0.8
    """Standard deviation of the terrain height."""
    relief_wavelength_m: float = 40.0
    """Size of hills and hollows."""
    ground: dict[str, float] = field(
        default_factory=lambda: {"short_grass": 0.5, "tall_grass": 0.3, "gravel": 0.2}
    )
    """Background materials and their weights."""
    ground_feature_m: float = 10.0
    """Size of background material patches."""
    puddles: int = 14
    """Water patches beside the trail."""
    mud_patches: int = 14
    """Mud patches beside the trail."""
    rubble_patches: int = 8
    """Rubble patches (non-traversable, gravel-like) beside the trail."""
    tall_grass_patches: int = 10
    """Tall-grass patches beside the trail, on top of the background's tall grass (which the
    verge mostly keeps back): with ``edge_hazards`` some line the trail's edge."""
    tall_grass_height_m: list[float] = field(default_factory=list)
    """Range of the tall grass's height, e.g. ``[0.45, 0.95]`` (``flint_sim.grass``: a visual
    sward over the tall-grass ground, its top ragged within the range); empty (the default) =
    painted flat on the ground. Off by default because standing grass hides the far ground and
    raises the layout baselines of ``flint sim audit`` (plugins/sim/README.md has the figures)."""
    edge_hazards: float = 0.75
    """Share of the water, mud, rubble and tall-grass patches placed at the trail's edge (eating
    into the verge and the trail's side, the centre line kept drivable) instead of beyond the
    verge."""
    lane_hazards: float = 0.15
    """Share of the edge patches laid across the trail's middle instead, with a lane of
    ``lane_m`` kept open at the other side of the trail (and its verge): a puddle or a mud hole
    on the driving line that the driver steers around, as on a real trail, so the ground straight
    ahead is not always the drivable kind. 0: every edge patch leaves the middle clear."""
    lane_m: float = 1.4
    """Width of the lane kept open inside the trail's edge beside a patch across the trail (the
    verge beyond it is kept open too)."""
    clear_middle_m: float = 0.7
    """Half width around the trail's centre line that no hazard covers (at least half the trail's
    own half width): the Husky (0.67 m wide) fits with room to spare, so edge hazards reach
    close beside its wheels, where the camera's bottom rows see them, and the driver keeps to
    the clear side as a person would."""
    verge_obstacles: float = 0.5
    """Share of the bushes, rocks, logs and trees stood in the verge, just off the trail
    surface (the rest beyond the verge): a trail lined with obstacles close beside the robot."""
    relief_range_m: list[float] = field(default_factory=lambda: [0.5, 1.0])
    """Per-log range of the terrain's ``relief_m`` (flat to hilly); empty = ``relief_m``."""
    patch_radius_m: list[float] = field(default_factory=lambda: [1.0, 3.0])
    """Radius range of the water, mud, rubble and tall-grass patches."""
    trees: int = 200
    bushes: int = 120
    rocks: int = 40
    logs: int = 20
    tree_trunk_m: list[float] = field(default_factory=lambda: [4.0, 9.0])
    """Range of a tree's bare trunk below its crown (the crown adds 2-6 m): tall trunks lift
    the crowns of near trees out of the camera's view and show the ground between them."""
    conifer_fraction: float = 0.4
    """Share of trees that are conifers (cone canopy) rather than round-canopy broadleaf."""
    obstacle_band_m: float = 28.0
    """Obstacles are placed within this distance of the trail edge (what the camera sees)."""
    palette: dict[str, MaterialStyle] = field(default_factory=_palette)
    objects: ObjectPalette = field(default_factory=ObjectPalette)
    trail: TrailConfig = field(default_factory=TrailConfig)
    sky_zenith: list[int] = field(default_factory=lambda: [70, 120, 200])
    sky_horizon: list[int] = field(default_factory=lambda: [190, 210, 230])
    haze: float = 0.35
    """How strongly distant ground fades to the horizon colour."""
    sun_elevation_deg: list[float] = field(default_factory=lambda: [35.0, 70.0])
    """Range the sun elevation is drawn from, per world."""
    light_colour: list[float] = field(default_factory=lambda: [1.0, 0.97, 0.92])


@dataclass
class CameraConfig:
    """The forward pinhole camera; default a TartanDrive-like wide aspect."""

    width: int = 512
    height: int = 272
    hfov_deg: float = 80.0
    """Horizontal field of view; square pixels, principal point at the image centre."""
    pitch_deg: float = 20.0
    """Downward pitch."""
    height_m: float = 0.8
    """Optical centre height above flat ground."""
    x_m: float = -0.45
    """Forward offset from base_link (behind the centre, so the robot's front is in view)."""
    rate_hz: float = 10.0
    near_m: float = 0.1
    far_m: float = 150.0
    height_range_m: list[float] = field(default_factory=lambda: [0.7, 0.95])
    """Per-log camera height drawn from [low, high] (recorded in ``T_base_camera``); empty:
    exactly ``height_m``. Varies the image row where a given distance appears."""
    pitch_range_deg: list[float] = field(default_factory=lambda: [16.0, 24.0])
    """Per-log downward pitch drawn from [low, high]; empty: exactly ``pitch_deg``."""
    shadows: bool = True
    """Cast shadows of obstacles and of the robot on the ground, from the world's sun (the
    simulator's own shadow map: pybullet's tiny-renderer shadow pass is never used, see
    ``flint_sim.shadows``)."""
    shadow_strength: float = 1.0
    """Share of the direct sunlight a shadow removes (1: exactly what the renderer's diffuse
    term added, so shadows weaken when clouds dim the sun)."""
    wet_reflections: bool = True
    """Water mirrors the sky and mud glints (strengths: ``MaterialStyle.reflect``, ``sheen``)."""
    texture_filter: float = 0.5
    """Blend weight of blurred copies where the renderer's nearest texel sampling shows: far
    pixels (texels smaller than a pixel alias) and near ground (texels several pixels wide
    show as blocks); 0: the renderer's samples as they are."""
    photometrics: bool = True
    """Apply the camera's exposure, white balance, motion blur and noise below; false: the
    rendered colours exactly (ground truth is never touched either way)."""
    exposure_ev: list[float] = field(default_factory=lambda: [-0.6, 0.3])
    """Per-log exposure level drawn from [low, high] stops (bright biomes clip above ~+0.4)."""
    exposure_drift_ev: float = 0.2
    """Amplitude (stops) of the slow exposure drift within a log (auto-exposure hunting)."""
    white_balance: float = 0.08
    """Per-log red and blue gains drawn within ± this relative range (green fixed)."""
    white_balance_drift: float = 0.02
    """Amplitude of the slow drift of the red and blue gains within a log."""
    shot_noise: float = 0.12
    """Shot noise: variance in DN² per DN of signal (photon noise grows with brightness)."""
    read_noise: float = 1.5
    """Read noise standard deviation in DN, added to every pixel."""
    shutter_s: float = 0.015
    """Exposure time for motion blur along the image flow; 0: no motion blur."""
    motion_blur_min_speed_mps: float = 0.5
    """Below this speed (and yaw rate times 1 m) frames are not motion blurred."""


@dataclass
class PhysicsConfig:
    """Simulation rates; each rate must divide ``physics_hz``."""

    physics_hz: int = 100
    odom_hz: int = 50
    control_hz: int = 10


@dataclass
class DriverConfig:
    """The scripted demonstrator that follows the trail like a cautious human driver."""

    speed_mps: list[float] = field(default_factory=lambda: [1.0, 2.0])
    """Cruise speed range; a new cruise speed is drawn every few seconds."""
    lateral_sigma_m: float = 0.25
    """Std of the wandering offset from the trail centre."""
    lateral_tau_s: float = 5.0
    """Correlation time of the wandering offset."""
    steer_noise: float = 0.04
    """Std of the yaw-rate jitter (rad/s)."""
    stops_per_minute: float = 0.8
    """Mean rate of stops (stationary segments)."""
    stop_s: list[float] = field(default_factory=lambda: [2.0, 6.0])
    """Duration range of a stop."""
    margin_m: float = 0.25
    """Clearance kept between the robot's footprint and the trail edge."""
    detours_per_minute: float = 5.0
    """Mean rate of detours off the trail (0 = never leave it): a planned drive over
    traversable off-trail ground (verge, gravel, grass, leaf litter) that rejoins the trail."""
    detour_length_m: list[float] = field(default_factory=lambda: [12.0, 35.0])
    """Range of the trail distance a detour spans (start to rejoin point)."""
    detour_offset_m: list[float] = field(default_factory=lambda: [2.5, 10.0])
    """Range of how far to the side of the trail a detour's middle waypoint lies."""
    clearance_m: float = 0.5
    """Clearance the detour planner keeps between the footprint and anything non-traversable
    (hazard ground, obstacles)."""
    resume_detours: bool = False
    """Drifted off a detour's path, plan the way back onto it a few metres on and drive the
    rest of the detour (off: give the detour up for the way back to the trail). On, the
    10-minute audit's logs drive 0.55 / 0.57 of the corridor off the trail in meadow and arid
    (0.34 / 0.34 with it off), but their layout baselines get easier (prior map 0.816 / 0.831
    against 0.797 / 0.797; plugins/sim/README.md), so it is off by default."""


@dataclass
class BagConfig:
    """How recordings are written."""

    fmt: str = "rosbag2-mcap"
    compressed_rgb: bool = False
    """Write ``/camera/image_raw/compressed`` (JPEG) instead of raw ``/camera/image_raw``."""
    compress: bool = True
    """zstd-compress the bag's chunks (lossless; about 7x smaller than raw, see the README)."""


@dataclass
class RecordConfig:
    """``flint sim record``: drive the demonstrator through a world and record a rosbag2."""

    out: str = "???"
    """Output bag directory."""
    seed: int = 0
    duration: float = 60.0
    """Simulated seconds to record."""
    overwrite: bool = False
    render: bool = True
    """Without rendering only odometry, tf, cmd_vel and hazards are written (fast trajectories)."""
    render_processes: int = 2
    """Processes that shoot the frames in turn while this one drives on and develops them
    (``flint_sim.render_process``: pybullet's renderer is single-threaded). 1 gives this
    process's own frames byte for byte; with 2 or more a few pixels of 0.4-2.2 % of the frames
    differ from them by a grey level or two (the renderer's colours depend a little on the
    frame it drew before), the same on every machine; 0: this process shoots them."""
    start_stamp_s: int = 1_700_000_000
    """Stamp of the first message: fixed, so equal seeds give byte-identical bags."""
    world: WorldConfig = field(default_factory=WorldConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    driver: DriverConfig = field(default_factory=DriverConfig)
    bag: BagConfig = field(default_factory=BagConfig)
    rellis_out: str | None = None
    """Also export every ``rellis_every``-th frame in RELLIS-3D layout under this folder."""
    rellis_every: int = 10
    rellis_sequence: str = "00000"
    """RELLIS-3D sequence (folder under ``rellis_out``) to export into; give each recording its
    own to share one tree (``overwrite=true`` replaces only this sequence)."""

    def __post_init__(self) -> None:
        if not self.duration > 0:
            raise ConfigError(
                f"sim record needs duration > 0 simulated seconds, got {self.duration}"
            )
        if self.render_processes < 0:
            raise ConfigError(
                f"sim record needs render_processes >= 0 (0: render in this process), got "
                f"{self.render_processes}"
            )


@dataclass
class PreviewConfig:
    """``flint sim preview``: a contact sheet of frames with ground-truth overlays."""

    out: str = "???"
    """Output PNG path."""
    seed: int = 0
    frames: int = 4
    """Frames on the sheet (one row each: RGB, semantic overlay, traversability overlay)."""
    spacing_s: float = 4.0
    """Simulated seconds between frames."""
    world: WorldConfig = field(default_factory=WorldConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    driver: DriverConfig = field(default_factory=DriverConfig)

    def __post_init__(self) -> None:
        if self.frames < 1 or not self.spacing_s > 0:
            raise ConfigError(
                f"sim preview needs frames >= 1 and spacing_s > 0, got frames={self.frames}, "
                f"spacing_s={self.spacing_s}"
            )


T = TypeVar("T")

CONF_PACKAGE = "flint_sim.conf"


def biome_names() -> list[str]:
    """Biomes shipped in ``flint_sim/conf/world``."""
    folder = resources.files(CONF_PACKAGE) / "world"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def load_biome(name: str, overrides: dict[str, Any] | None = None) -> WorldConfig:
    """The packaged biome ``name`` (e.g. "forest"), with optional overrides merged on top."""
    path = resources.files(CONF_PACKAGE) / "world" / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown world {name!r}; available: {', '.join(biome_names())}")
    node = OmegaConf.merge(OmegaConf.create(path.read_text()), OmegaConf.create(overrides or {}))
    return to_dataclass(WorldConfig, node, f"world {name!r}")


def to_dataclass(schema: type[T], cfg: Any, what: str) -> T:
    """Merge a composed Hydra/OmegaConf node (or dict) onto ``schema``; unknown keys are errors."""
    node = cfg if isinstance(cfg, DictConfig) else OmegaConf.create(cfg or {})
    try:
        merged = OmegaConf.merge(OmegaConf.structured(schema), node)
        missing = sorted(OmegaConf.missing_keys(merged))
        if missing:
            raise ConfigError(f"{what} needs {', '.join(missing)}: pass e.g. {missing[0]}=<value>")
        obj = OmegaConf.to_object(merged)
    except OmegaConfBaseException as exc:
        raise omegaconf_error(what, exc) from exc
    assert isinstance(obj, schema)
    return obj
