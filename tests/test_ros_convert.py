"""Conversions between ROS messages and FLINT types, with real rosbags message classes."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from flint.core.errors import FrameError
from flint.core.types import CameraModel, Costmap
from flint.io import ros_convert as rc
from flint.io.rosbag2_writer import ros1_typestore

ROS2 = get_typestore(Stores.ROS2_JAZZY)
ROS1 = ros1_typestore()
STAMP = 1_700_000_000_123_456_789


def _roundtrip_cdr(msg: object) -> object:
    msgtype = msg.__msgtype__  # type: ignore[attr-defined]
    return ROS2.deserialize_cdr(ROS2.serialize_cdr(msg, msgtype), msgtype)


def _random_rotation(seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


# --- images --------------------------------------------------------------------------------


@pytest.mark.parametrize("padding", [0, 5])
@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8", "mono8"])
def test_image_to_rgb_decodes_each_encoding(make_raw_image, make_pattern_image, encoding, padding):
    rgb = make_pattern_image(3, 7, 5)
    msg, expected = make_raw_image(rgb, encoding, STAMP, "cam", ROS2, padding)
    out = rc.image_to_rgb(_roundtrip_cdr(msg))
    assert out.dtype == np.uint8 and out.shape == (5, 7, 3)
    np.testing.assert_array_equal(out, expected)


@pytest.mark.parametrize("encoding", ["16UC1", "mono16", "bayer_rggb8", "yuv422", "32FC1"])
def test_image_to_rgb_rejects_unsupported_encoding(make_raw_image, make_pattern_image, encoding):
    msg, _ = make_raw_image(make_pattern_image(0, 4, 3), encoding, STAMP, "cam", ROS2)
    with pytest.raises(FrameError, match=encoding) as info:
        rc.image_to_rgb(msg)
    assert all(e in str(info.value) for e in rc.SUPPORTED_ENCODINGS)


def test_image_to_rgb_rejects_short_data(make_raw_image, make_pattern_image):
    msg, _ = make_raw_image(make_pattern_image(0, 4, 3), "rgb8", STAMP, "cam", ROS2)
    msg.data = msg.data[:-1]
    with pytest.raises(FrameError, match="needs 36 bytes, got 35"):
        rc.image_to_rgb(msg)


def test_rgb_to_image_msg_roundtrip(make_pattern_image):
    rgb = make_pattern_image(1, 6, 4)
    msg = rc.rgb_to_image_msg(rgb, STAMP, "cam", ROS2)
    back = _roundtrip_cdr(msg)
    assert (back.encoding, back.step, back.header.frame_id) == ("rgb8", 18, "cam")
    assert rc.stamp_to_ns(back.header.stamp) == STAMP
    np.testing.assert_array_equal(rc.image_to_rgb(back), rgb)


@pytest.mark.parametrize(("fmt", "tolerance"), [("png", 0), ("jpeg", 12)])
def test_compressed_roundtrip(make_pattern_image, fmt, tolerance):
    rgb = make_pattern_image(2, 32, 24)
    msg = _roundtrip_cdr(rc.rgb_to_compressed_msg(rgb, STAMP, "cam", ROS2, fmt))
    out = rc.compressed_to_rgb(msg)
    assert out.shape == rgb.shape
    assert np.abs(out.astype(int) - rgb).max() <= tolerance


@pytest.mark.parametrize("data", [b"", b"\xff\xd8\xff garbage, not a jpeg"])
def test_compressed_undecodable_is_frame_error(data):
    msg = ROS2.types["sensor_msgs/msg/CompressedImage"](
        header=rc.header(STAMP, "cam", ROS2), format="jpeg", data=np.frombuffer(data, np.uint8)
    )
    with pytest.raises(FrameError, match="could not decode 'jpeg' CompressedImage"):
        rc.compressed_to_rgb(msg)


# --- camera info -----------------------------------------------------------------------------


@pytest.mark.parametrize("typestore", [ROS2, ROS1], ids=["ros2", "ros1"])
def test_camera_info_roundtrip(typestore):
    camera = CameraModel(
        np.array([[400.0, 0, 320], [0, 410, 240], [0, 0, 1]]),
        640,
        480,
        np.array([0.1, -0.2, 0, 0, 0.01]),
    )
    msg = rc.camera_model_to_camera_info(camera, STAMP, "cam", typestore)
    assert hasattr(msg, "K" if typestore is ROS1 else "k")
    model = rc.camera_info_to_model(msg)
    np.testing.assert_array_equal(model.K, camera.K)
    np.testing.assert_array_equal(model.distortion, camera.distortion)
    assert (model.width, model.height, model.distortion_model) == (640, 480, "plumb_bob")


@pytest.mark.parametrize("k", [np.zeros(9), np.full(9, np.nan)], ids=["zero", "nan"])
def test_uncalibrated_camera_info_is_frame_error(k):
    msg = rc.camera_model_to_camera_info(CameraModel.from_fov(8, 6, 90), STAMP, "cam", ROS2)
    msg.k = k
    with pytest.raises(FrameError, match="camera is uncalibrated"):
        rc.camera_info_to_model(msg)


def test_ros1_header_has_seq():
    assert rc.header(STAMP, "cam", ROS1).seq == 0
    assert not hasattr(rc.header(STAMP, "cam", ROS2), "seq")


# --- transforms ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "R",
    [
        np.eye(3),
        *(np.diag(d) for d in ([1, -1, -1], [-1, 1, -1], [-1, -1, 1])),
        *map(_random_rotation, range(4)),
    ],
    ids=lambda R: str(np.round(np.trace(R), 2)),
)
def test_transform_roundtrip(R):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = (1.5, -2.0, 0.25)
    msg = rc.matrix_to_transform(T, ROS2)
    assert msg.rotation.w >= 0
    np.testing.assert_allclose(rc.transform_to_matrix(msg.translation, msg.rotation), T, atol=1e-12)
    pose = rc.matrix_to_pose(T, ROS2)
    np.testing.assert_allclose(rc.pose_to_matrix(pose), T, atol=1e-12)


def test_quaternion_matches_known_rotation():
    s = np.sqrt(0.5)
    R = rc.quaternion_to_matrix(np.array([0.0, 0.0, s, s]))  # +90 deg about z
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_transform_is_frame_error(bad):
    T = np.eye(4)
    T[0, 3] = bad
    with pytest.raises(FrameError):
        rc.matrix_to_transform(T, ROS2)
    pose = rc.matrix_to_pose(np.eye(4), ROS2)
    pose.orientation.w = bad
    with pytest.raises(FrameError, match="NaN or infinite"):
        rc.pose_to_matrix(pose)


def test_zero_quaternion_is_frame_error():
    with pytest.raises(FrameError, match="zero"):
        rc.quaternion_to_matrix(np.zeros(4))


def test_transform_rows_match_one_by_one_and_refuse_the_same_rows():
    """A log's transforms at once: each good row bit for bit transform_to_matrix's, each bad
    row (non-finite, zero quaternion) NaN with transform_to_matrix's own message."""
    poses = []
    for i in range(6):
        T = np.eye(4)
        T[:3, :3] = _random_rotation(i)
        T[:3, 3] = (i, -2.0 * i, 0.25)
        poses.append(rc.matrix_to_pose(T, ROS2))
    poses[1].position.y = np.nan
    poses[3].orientation.x = poses[3].orientation.y = poses[3].orientation.z = 0.0
    poses[3].orientation.w = 0.0
    poses[4].orientation.w = np.inf
    rows = [rc.transform_row(p.position, p.orientation) for p in poses]
    matrices, errors = rc.transform_rows(rows)
    assert sorted(errors) == [1, 3, 4]
    for i, pose in enumerate(poses):
        if i in errors:
            assert np.isnan(matrices[i]).all()
            with pytest.raises(FrameError) as one:
                rc.pose_to_matrix(pose)
            assert errors[i] == str(one.value)
        else:
            np.testing.assert_array_equal(matrices[i], rc.pose_to_matrix(pose))
    empty, none = rc.transform_rows([])
    assert empty.shape == (0, 4, 4) and none == {}


@pytest.mark.parametrize("typestore", [ROS2, ROS1], ids=["ros2", "ros1"])
def test_tf_message_roundtrip(typestore):
    T = np.eye(4)
    T[:3, :3] = _random_rotation(7)
    edges = [rc.Transform("base_link", "cam", T), rc.Transform("odom", "base_link", np.eye(4))]
    msg = rc.tf_message(edges, STAMP, typestore)
    back = rc.tf_message_transforms(msg)
    assert [(s, e.parent_frame, e.child_frame) for s, e in back] == [
        (STAMP, "base_link", "cam"),
        (STAMP, "odom", "base_link"),
    ]
    np.testing.assert_allclose(back[0][1].matrix, T, atol=1e-12)


def test_odometry_builder():
    T = rc.pose_to_matrix(rc.matrix_to_pose(np.eye(4), ROS2))
    msg = _roundtrip_cdr(rc.matrix_to_odometry(T, STAMP, "odom", "base_link", ROS2))
    assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
    np.testing.assert_allclose(rc.pose_to_matrix(msg.pose.pose), T)


# --- occupancy grid --------------------------------------------------------------------------


def test_costmap_to_occupancy_grid_keeps_cells_row_major():
    data = np.random.default_rng(0).integers(-1, 101, size=(3, 5)).astype(np.int8)
    costmap = Costmap(data, 0.2, (1.0, -2.0, 0.1), np.pi / 3, "odom", STAMP)
    msg = _roundtrip_cdr(rc.costmap_to_occupancy_grid(costmap, ROS2))
    info = msg.info
    assert (info.width, info.height, msg.header.frame_id) == (5, 3, "odom")
    assert info.resolution == pytest.approx(0.2)
    assert rc.stamp_to_ns(msg.header.stamp) == rc.stamp_to_ns(info.map_load_time) == STAMP
    assert msg.data.dtype == np.int8
    for row, col in [(0, 0), (0, 4), (2, 1)]:
        assert msg.data[row * info.width + col] == data[row, col]
    np.testing.assert_array_equal(msg.data, data.reshape(-1))
    origin = rc.pose_to_matrix(info.origin)
    np.testing.assert_allclose(origin[:3, 3], (1.0, -2.0, 0.1))
    assert np.arctan2(origin[1, 0], origin[0, 0]) == pytest.approx(np.pi / 3)
