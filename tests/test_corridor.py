"""The driven corridor: wheel tracks of future poses drawn into the current camera image."""

from __future__ import annotations

import numpy as np
import pytest

from flint.core.corridor import driven_corridor, wheel_contacts
from flint.core.errors import ConfigError
from flint.core.robot import RobotGeometry
from flint.core.types import forward_camera

GEOM = RobotGeometry()


def straight(distance_m: float, n: int = 200, yaw: float = 0.0) -> np.ndarray:
    """Base poses driving ``distance_m`` straight ahead from the origin, heading ``yaw``."""
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    c, s = np.cos(yaw), np.sin(yaw)
    poses[:, :2, :2] = [[c, -s], [s, c]]
    d = np.linspace(0, distance_m, n)
    poses[:, 0, 3], poses[:, 1, 3] = c * d, s * d
    return poses


def project(camera, T_base_camera, point_base) -> tuple[float, float]:
    """An independent pinhole projection of one base-frame point."""
    p = np.linalg.inv(T_base_camera) @ np.append(point_base, 1.0)
    u = camera.K[0, 0] * p[0] / p[2] + camera.K[0, 2]
    v = camera.K[1, 1] * p[1] / p[2] + camera.K[1, 2]
    return u, v


def test_wheel_contacts_sit_half_a_track_left_and_right_on_the_ground() -> None:
    contacts = wheel_contacts(straight(2.0, n=3, yaw=np.pi / 2), GEOM)
    assert contacts.shape == (3, 2, 3)
    np.testing.assert_allclose(contacts[0, 0], [-GEOM.track_m / 2, 0, 0], atol=1e-12)
    np.testing.assert_allclose(contacts[-1, 1], [GEOM.track_m / 2, 2.0, 0], atol=1e-12)


def test_straight_drive_marks_both_wheel_tracks_and_not_between_them() -> None:
    camera, T_bc = forward_camera(320, 240, hfov_deg=90, height_m=1.0, pitch_deg=20)
    corridor = driven_corridor(camera, T_bc, np.eye(4), straight(4.0), GEOM)
    for x in (1.5, 2.5, 3.5):
        for y in GEOM.wheel_offsets():
            u, v = project(camera, T_bc, np.array([x, y, 0.0]))
            assert corridor.mask[round(v), round(u)], (x, y)
        u, v = project(camera, T_bc, np.array([x, 0.0, 0.0]))  # between the wheels
        assert not corridor.mask[round(v), round(u)]
    u, v = project(camera, T_bc, np.array([5.0, GEOM.track_m / 2, 0.0]))  # beyond the horizon
    assert not corridor.mask[round(v), round(u)]


def test_track_width_on_the_image_is_the_tyre_width() -> None:
    camera, T_bc = forward_camera(640, 480, hfov_deg=90, height_m=1.0, pitch_deg=20)
    corridor = driven_corridor(camera, T_bc, np.eye(4), straight(4.0), GEOM)
    y = GEOM.track_m / 2
    _, v = project(camera, T_bc, np.array([2.0, y, 0.0]))
    row = corridor.mask[round(v)]
    u_in, _ = project(camera, T_bc, np.array([2.0, y + GEOM.wheel_width_m / 2, 0.0]))
    u_out, _ = project(camera, T_bc, np.array([2.0, y - GEOM.wheel_width_m / 2, 0.0]))
    left = np.flatnonzero(row[: camera.width // 2])
    assert abs(left.min() - u_in) <= 1.5 and abs(left.max() - u_out) <= 1.5


def test_poses_behind_the_camera_are_clipped_not_wrapped() -> None:
    camera, T_bc = forward_camera(160, 120)
    backwards = straight(3.0, yaw=np.pi)  # reversing away from the view
    corridor = driven_corridor(camera, T_bc, np.eye(4), backwards, GEOM)
    assert not corridor.mask.any()


def test_patch_fraction_is_the_share_of_covered_pixels() -> None:
    camera, T_bc = forward_camera(320, 240, hfov_deg=90, height_m=1.0, pitch_deg=20)
    corridor = driven_corridor(camera, T_bc, np.eye(4), straight(4.0), GEOM)
    frac = corridor.patch_fraction((12, 16))
    assert frac.shape == (12, 16) and frac.min() >= 0 and frac.max() <= 1
    assert frac.mean() == pytest.approx(corridor.mask.mean(), abs=1e-6)


def test_geometry_rejects_impossible_values() -> None:
    with pytest.raises(ConfigError, match="track_m"):
        RobotGeometry(track_m=-1)
    with pytest.raises(ConfigError, match="no field"):
        RobotGeometry.from_dict({"trak_m": 0.5})
    assert RobotGeometry.from_dict(GEOM.as_dict()) == GEOM
