"""The log carries the robot's geometry: a base_footprint frame, the ground offset and the wheel
geometry, read by BagSource on its own; a corridor drawn from them lands where the wheels touch."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from flint.core.corridor import driven_corridor, wheel_contacts
from flint.io.bag_source import BagSource
from flint_sim.config import CameraConfig, RecordConfig
from flint_sim.recorder import record
from flint_sim.robot import BASE_HEIGHT_M, HUSKY_GEOMETRY
from flint_sim.simulation import world_seed
from flint_sim.terrain import generate_layout

HORIZON_S = 2.0


@pytest.fixture(scope="module")
def drive(tmp_path_factory, world_factory):
    cfg = RecordConfig(
        out=str(tmp_path_factory.mktemp("geom") / "bag"),
        seed=5,
        duration=4.0,
        world=world_factory(),
        camera=CameraConfig(width=512, height=272),
    )
    record(cfg)
    return cfg


def _source(cfg: RecordConfig, **options) -> BagSource:
    return BagSource(BagSource.Config(path=cfg.out, **options))


def _true_contacts_px(cfg: RecordConfig, frame, later) -> np.ndarray:
    """Where the wheels really touch the terrain at ``later`` (sim odometry is ground truth, the
    terrain height comes from the world's own heightfield), seen by the camera of ``frame``."""
    layout = _layout(cfg)
    ly = HUSKY_GEOMETRY.track_m / 2
    T_world_link = later @ _raise(BASE_HEIGHT_M)  # back to base_link
    mid = np.array([[0.0, ly, 0, 1], [0.0, -ly, 0, 1]]) @ T_world_link.T  # below the wheels
    xyz = np.column_stack([mid[:, :2], layout.height_at(mid[:, :2])])
    T_world_camera = frame.T_odom_base @ frame.T_base_camera
    cam = (xyz - T_world_camera[:3, 3]) @ T_world_camera[:3, :3]
    uv = cam @ frame.camera.K.T
    return uv[:, :2] / uv[:, 2:3]


_LAYOUTS: dict[str, Any] = {}


def _layout(cfg: RecordConfig) -> Any:
    """The log's world layout, generated once per log (the simulator's own, from its seed)."""
    if cfg.out not in _LAYOUTS:
        rng = np.random.default_rng(world_seed(cfg.seed, cfg.world.name).spawn(4)[0])
        _LAYOUTS[cfg.out] = generate_layout(cfg.world, rng)
    return _LAYOUTS[cfg.out]


def _raise(dz: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = dz
    return T


def _flint_contacts_px(source: BagSource, frame) -> np.ndarray:
    future = source.future_poses(frame.stamp_ns, HORIZON_S)
    geometry = source.robot_geometry
    assert geometry is not None
    contacts = wheel_contacts(future[-1:], geometry)[0]  # (2, 3) at the horizon
    T_world_camera = frame.T_odom_base @ frame.T_base_camera
    cam = (contacts - T_world_camera[:3, 3]) @ T_world_camera[:3, :3]
    uv = cam @ frame.camera.K.T
    return uv[:, :2] / uv[:, 2:3]


def test_the_log_says_where_the_ground_is_and_what_the_robot_is(drive) -> None:
    source = _source(drive)
    frame = next(iter(source.frames()))
    assert source.robot_geometry == HUSKY_GEOMETRY
    # the frame's base is on the ground: the camera sits its mounting height above it
    low, high = drive.camera.height_range_m or [drive.camera.height_m] * 2
    assert low - 1e-6 <= frame.T_base_camera[2, 3] <= high + 1e-6


def test_corridor_from_the_logged_geometry_hits_the_true_wheel_contact_at_2_s(drive) -> None:
    source = _source(drive)
    frames = list(source.frames())
    moving = [f for f in frames if f.stamp_ns + HORIZON_S * 1e9 <= frames[-1].stamp_ns]
    errors = []
    for frame in moving[:: max(1, len(moving) // 4)]:
        later = source.future_poses(frame.stamp_ns, HORIZON_S)[-1]
        err = np.linalg.norm(
            _flint_contacts_px(source, frame) - _true_contacts_px(drive, frame, later), axis=1
        )
        errors.append(err.max())
    assert errors and max(errors) <= 2.0, errors
    print(
        f"corridor vs true wheel contact at 2 s: max {max(errors):.2f} px over {len(errors)} frames"
    )


def test_without_the_ground_offset_the_corridor_misses(drive) -> None:
    """The same check fails when base_link is taken as the ground (the old default)."""
    source = _source(drive, ground_offset_m=0.0)
    frames = list(source.frames())
    frame = frames[0]
    later = source.future_poses(frame.stamp_ns, HORIZON_S)[-1] @ _raise(-BASE_HEIGHT_M)
    err = np.linalg.norm(
        _flint_contacts_px(source, frame) - _true_contacts_px(drive, frame, later), axis=1
    )
    assert err.max() > 2.0
    print(f"with ground_offset_m=0: {err.max():.1f} px")


def test_the_corridor_mask_covers_the_true_contacts(drive) -> None:
    source = _source(drive)
    frame = next(iter(source.frames()))
    future = source.future_poses(frame.stamp_ns, HORIZON_S, step_s=0.02)
    corridor = driven_corridor(
        frame.camera, frame.T_base_camera, frame.T_odom_base, future, HUSKY_GEOMETRY
    )
    for u, v in _true_contacts_px(drive, frame, future[-1]):
        r, c = round(v), round(u)
        window = corridor.mask[max(r - 2, 0) : r + 3, max(c - 2, 0) : c + 3]
        assert window.any(), (u, v)


def test_two_biomes_with_the_same_seed_drive_different_trails(
    world_factory, tmp_path: Path
) -> None:
    from flint_sim.terrain import generate_layout as layout_of

    trails = []
    for biome in ("forest", "meadow"):
        world = world_factory(biome)
        rng = np.random.default_rng(world_seed(3, world.name).spawn(4)[0])
        trails.append(layout_of(world, rng).trail.points)
    n = min(len(t) for t in trails)
    gap = np.linalg.norm(trails[0][:n] - trails[1][:n], axis=1)
    assert np.median(gap) > 1.0
