"""The recorded pinhole K and T_base_camera are exactly the ones pybullet renders with."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from flint.core.types import CameraModel
from flint_sim.camera import (
    OPTICAL_TO_GL,
    draw_mounting,
    intrinsics,
    mount,
    projection_matrix,
    view_matrix,
)
from flint_sim.config import CameraConfig
from flint_sim.render import camera_streams, log_mounting
from flint_sim.robot import BASE_HEIGHT_M
from flint_sim.scene import quiet_stdout
from flint_sim.simulation import Simulation


def test_projection_matches_pybullets_own_for_a_centred_camera() -> None:
    cam = intrinsics(CameraConfig(width=512, height=272, hfov_deg=80))
    vfov = np.degrees(2 * np.arctan(cam.height / 2 / cam.K[1, 1]))
    ours = projection_matrix(cam, 0.1, 150.0, sample_offset=0.0)
    theirs = p.computeProjectionMatrixFOV(vfov, cam.width / cam.height, 0.1, 150.0)
    np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-9)


def test_tiny_renderer_offset_moves_only_the_principal_point() -> None:
    cam = intrinsics(CameraConfig(width=512, height=272))
    shifted = np.reshape(projection_matrix(cam, 0.1, 150.0), (4, 4)).T
    textbook = np.reshape(projection_matrix(cam, 0.1, 150.0, sample_offset=0.0), (4, 4)).T
    diff = shifted - textbook
    assert diff[0, 2] == pytest.approx(1 / cam.width) and diff[1, 2] == pytest.approx(
        1 / cam.height
    )
    diff[0, 2] = diff[1, 2] = 0
    assert not diff.any()


def test_view_matrix_matches_pybullets_look_at() -> None:
    T = mount(CameraConfig(pitch_deg=15), BASE_HEIGHT_M)
    T[:3, 3] = [1.0, 2.0, 0.8]
    eye = T[:3, 3]
    forward, down = T[:3, 2], T[:3, 1]
    theirs = p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), (-down).tolist())
    np.testing.assert_allclose(view_matrix(T), theirs, atol=1e-6)
    assert np.allclose(OPTICAL_TO_GL @ OPTICAL_TO_GL, np.eye(4))


@pytest.fixture
def client():
    with quiet_stdout():
        cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


@pytest.mark.parametrize("principal_shift", [(0.0, 0.0), (17.3, -9.6)])
def test_rendered_marker_lands_where_K_projects_it(
    client: int, principal_shift: tuple[float, float]
) -> None:
    """A sphere's pixel centroid equals K T^-1 X to a fraction of a pixel, off-centre K included."""
    base = intrinsics(CameraConfig(width=320, height=170))
    K = base.K.copy()
    K[0, 2] += principal_shift[0]
    K[1, 2] += principal_shift[1]
    cam = CameraModel(K, base.width, base.height)
    T_wc = mount(CameraConfig(pitch_deg=10), BASE_HEIGHT_M)
    centre = T_wc[:3, :3] @ np.array([0.7, 0.4, 6.0]) + T_wc[:3, 3]
    shape = p.createVisualShape(p.GEOM_SPHERE, radius=0.35, physicsClientId=client)
    p.createMultiBody(0, -1, shape, centre.tolist(), physicsClientId=client)
    _, _, _, _, seg = p.getCameraImage(
        cam.width,
        cam.height,
        view_matrix(T_wc),
        projection_matrix(cam, 0.1, 50),
        renderer=p.ER_TINY_RENDERER,
        physicsClientId=client,
    )
    v, u = np.nonzero(np.asarray(seg).reshape(cam.height, cam.width) >= 0)
    X = np.linalg.inv(T_wc) @ np.append(centre, 1)
    expected = (K @ X[:3])[:2] / X[2]
    assert len(u) > 300
    np.testing.assert_allclose([u.mean(), v.mean()], expected, atol=0.1)


@pytest.mark.parametrize("ranges", [True, False])
def test_camera_is_mounted_as_drawn_and_recorded(world, ranges: bool) -> None:
    """The drawn height and pitch are where the camera really is, and what T_base_camera says;
    with empty ranges the config's height_m and pitch_deg exactly."""
    extra = {} if ranges else {"height_range_m": [], "pitch_range_deg": []}
    cfg = CameraConfig(width=64, height=34, **extra)
    with Simulation(world, 0, camera=cfg) as sim:
        rig = sim.rig
        T_wc = sim.robot.T_world_base() @ rig.T_base_camera
        ground = float(sim.layout.height_at(T_wc[:2, 3]))
        assert T_wc[2, 3] - ground == pytest.approx(rig.height_m, abs=0.05)
        pitch = np.degrees(np.arcsin(-T_wc[2, 2]))
        assert pitch == pytest.approx(rig.pitch_deg, abs=3.0)
        np.testing.assert_allclose(
            rig.T_base_camera, mount(cfg, BASE_HEIGHT_M, rig.height_m, rig.pitch_deg)
        )
        assert np.degrees(np.arcsin(-rig.T_base_camera[2, 2])) == pytest.approx(rig.pitch_deg)
        assert rig.T_base_camera[2, 3] + BASE_HEIGHT_M == pytest.approx(rig.height_m)
        if not ranges:
            assert (rig.height_m, rig.pitch_deg) == (cfg.height_m, cfg.pitch_deg)


def test_mounting_draws_land_in_range_and_differ_between_seeds(world) -> None:
    cfg = CameraConfig(width=32, height=17, height_range_m=[0.6, 1.1], pitch_range_deg=[8, 22])
    drawn = set()
    for seed in range(6):
        h, pitch = draw_mounting(cfg, camera_streams(np.random.SeedSequence(seed))[0])
        assert 0.6 <= h <= 1.1 and 8 <= pitch <= 22
        drawn.add((round(h, 6), round(pitch, 6)))
    assert len(drawn) == 6
    a = draw_mounting(cfg, camera_streams(np.random.SeedSequence(3))[0])
    assert a == draw_mounting(cfg, camera_streams(np.random.SeedSequence(3))[0])


def test_a_reversed_mounting_range_is_a_config_error() -> None:
    from flint.core.errors import ConfigError

    cfg = CameraConfig(height_range_m=[1.0, 0.5])
    with pytest.raises(ConfigError, match="height_range_m"):
        draw_mounting(cfg, np.random.default_rng(0))


def test_recorded_static_tf_is_the_drawn_mounting(tmp_path, world) -> None:
    """The bag's base_link -> camera transform is this log's drawn height and pitch."""
    from rosbags.highlevel import AnyReader

    from flint.io.ros_convert import tf_message_transforms
    from flint.io.rosbag2_writer import ros2_typestore
    from flint_sim.config import RecordConfig
    from flint_sim.recorder import record
    from flint_sim.simulation import world_seed

    cfg = RecordConfig(
        out=str(tmp_path / "bag"),
        seed=6,
        duration=0.2,
        world=world,
        camera=CameraConfig(width=48, height=26),
    )
    record(cfg)
    with AnyReader([tmp_path / "bag"], default_typestore=ros2_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == "/tf_static"]
        _, _, raw = next(iter(reader.messages(connections=conns)))
        msg = reader.deserialize(raw, conns[0].msgtype)
    edge = {e.child_frame: e for _, e in tf_message_transforms(msg)}["camera_optical_frame"]
    height, pitch = log_mounting(cfg.camera, world_seed(cfg.seed, world.name))
    assert (height, pitch) != (cfg.camera.height_m, cfg.camera.pitch_deg)
    np.testing.assert_allclose(
        edge.matrix, mount(cfg.camera, BASE_HEIGHT_M, height, pitch), atol=1e-12
    )
