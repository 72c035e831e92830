"""Conversions between ROS messages (rosbags message objects) and FLINT types / numpy arrays.

This is the one adapter module between ROS messages and the core: decoders turn messages into
numpy arrays and :mod:`flint.core.types` values, builders do the reverse. Decoders accept ROS 2
messages and ROS 1 messages read through ``rosbags.highlevel.AnyReader`` (same field names, except
``CameraInfo``'s upper-case ``D``/``K``/``R``/``P`` and ``Header.seq`` in ROS 1). Builders take the
typestore the messages will be serialized with, so the bag writer, a live rclpy sink and a DDS
sink can share them; none of them knows about files.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from flint.core.errors import FrameError
from flint.core.trajectory import matrix_to_quaternion as matrix_to_quaternion  # re-exported
from flint.core.trajectory import quaternion_to_matrix as quaternion_to_matrix  # re-exported
from flint.core.types import CameraModel, Costmap

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

#: Raw ``sensor_msgs/Image`` encodings FLINT reads: channels and the OpenCV conversion to RGB.
_ENCODINGS: dict[str, tuple[int, int | None]] = {
    "rgb8": (3, None),
    "bgr8": (3, cv2.COLOR_BGR2RGB),
    "rgba8": (4, cv2.COLOR_RGBA2RGB),
    "bgra8": (4, cv2.COLOR_BGRA2RGB),
    "mono8": (1, cv2.COLOR_GRAY2RGB),
}
SUPPORTED_ENCODINGS: tuple[str, ...] = tuple(_ENCODINGS)


@dataclass(frozen=True)
class Transform:
    """One tf edge: ``matrix`` is T_parent_child, mapping points from ``child_frame`` to ``parent_frame``."""

    parent_frame: str
    child_frame: str
    matrix: np.ndarray


# --------------------------------------------------------------------------------------------
# time and quaternions


def stamp_to_ns(stamp: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time`` (ROS 1 ``time`` reads as the same type)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


# --------------------------------------------------------------------------------------------
# decoders: message -> numpy / FLINT


def _vec(msg: Any, names: str) -> np.ndarray:
    return np.array([float(getattr(msg, n)) for n in names])


def transform_to_matrix(translation: Any, rotation: Any) -> np.ndarray:
    """4x4 transform of a ``Vector3``/``Point`` translation and a ``Quaternion`` rotation."""
    return _matrix(_vec(translation, "xyz"), _vec(rotation, "xyzw"))


def transform_row(translation: Any, rotation: Any) -> tuple[float, ...]:
    """``(tx, ty, tz, qx, qy, qz, qw)`` of a translation and a rotation, unchecked: a row for
    :func:`transform_rows`, which converts a whole log's transforms at once."""
    t, q = translation, rotation
    return (t.x, t.y, t.z, q.x, q.y, q.z, q.w)


def transform_rows(rows: Sequence[Sequence[float]]) -> tuple[np.ndarray, dict[int, str]]:
    """4x4 transforms ``(N, 4, 4)`` of N :func:`transform_row` rows in one vectorised pass (a
    bag's first pass: per message it was most of the time after reading). A row that
    :func:`transform_to_matrix` refuses is all NaN, and its error message is in the dict under
    its index."""
    v = np.asarray(rows, dtype=np.float64).reshape(-1, 7)
    out = np.full((len(v), 4, 4), np.nan)
    good = np.all(np.isfinite(v), axis=1) & (np.linalg.norm(v[:, 3:], axis=1) >= 1e-12)
    out[good] = np.eye(4)
    out[good, :3, :3] = quaternion_to_matrix(v[good, 3:])
    out[good, :3, 3] = v[good, :3]
    errors = {}
    for i in np.flatnonzero(~good):
        try:
            _matrix(v[i, :3], v[i, 3:])
        except FrameError as exc:
            errors[int(i)] = str(exc)
    return out, errors


def _matrix(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise FrameError(
            f"transform contains NaN or infinite values: t={t.tolist()} q={q.tolist()}"
        )
    T = np.eye(4)
    T[:3, :3] = quaternion_to_matrix(q)
    T[:3, 3] = t
    return T


def pose_to_matrix(pose: Any) -> np.ndarray:
    """4x4 transform of a ``geometry_msgs/Pose`` (e.g. ``Odometry.pose.pose``)."""
    return transform_to_matrix(pose.position, pose.orientation)


def transform_stamped_row(msg: Any) -> tuple[int, str, str, tuple[float, ...]]:
    """(header stamp ns, parent frame, child frame, :func:`transform_row`) of a
    ``geometry_msgs/TransformStamped``, ROS 1 leading slashes dropped; unchecked."""
    row = transform_row(msg.transform.translation, msg.transform.rotation)
    parent, child = msg.header.frame_id.lstrip("/"), msg.child_frame_id.lstrip("/")
    return stamp_to_ns(msg.header.stamp), parent, child, row


def transform_stamped_to_edge(msg: Any) -> tuple[int, Transform]:
    """(header stamp ns, edge) of a ``geometry_msgs/TransformStamped``; NaN is a FrameError."""
    stamp, parent, child, row = transform_stamped_row(msg)
    t = np.array(row, dtype=np.float64)
    return stamp, Transform(parent, child, _matrix(t[:3], t[3:]))


def tf_message_transforms(msg: Any) -> list[tuple[int, Transform]]:
    """The (stamp ns, edge) pairs of a ``tf2_msgs/TFMessage``; ROS 1 leading slashes dropped."""
    return [transform_stamped_to_edge(ts) for ts in msg.transforms]


def image_to_rgb(msg: Any) -> np.ndarray:
    """(H, W, 3) uint8 RGB copy of a raw ``sensor_msgs/Image``, honouring ``step`` row padding."""
    encoding = str(msg.encoding).lower()
    if encoding not in _ENCODINGS:
        raise FrameError(
            f"image encoding {msg.encoding!r} is not supported; "
            f"supported encodings: {', '.join(SUPPORTED_ENCODINGS)}"
        )
    channels, code = _ENCODINGS[encoding]
    pixels = _rows(msg, channels, f"{encoding} image").reshape(int(msg.height), -1, channels)
    if code is None:
        return pixels.copy()
    return cv2.cvtColor(np.ascontiguousarray(pixels), code)


#: Single-channel label encodings (class ids, masks) and their numpy dtypes.
_LABEL_ENCODINGS: dict[str, np.dtype[Any]] = {
    "mono8": np.dtype(np.uint8),
    "8uc1": np.dtype(np.uint8),
    "mono16": np.dtype(np.uint16),
    "16uc1": np.dtype(np.uint16),
}


def label_image_to_array(msg: Any) -> np.ndarray:
    """(H, W) uint8/uint16 copy of a single-channel ``sensor_msgs/Image`` (labels, masks, ids)."""
    encoding = str(msg.encoding).lower()
    if encoding not in _LABEL_ENCODINGS:
        raise FrameError(
            f"label image encoding {msg.encoding!r} is not single-channel; "
            f"supported: {', '.join(_LABEL_ENCODINGS)}"
        )
    dtype = _LABEL_ENCODINGS[encoding].newbyteorder(">" if msg.is_bigendian else "<")
    rows = _rows(msg, dtype.itemsize, f"{encoding} label image")
    return np.ascontiguousarray(rows).view(dtype).astype(dtype.newbyteorder("="))


def _rows(msg: Any, pixel_bytes: int, what: str) -> np.ndarray:
    """The ``(H, W * pixel_bytes)`` uint8 pixel rows of a raw ``sensor_msgs/Image``, the
    ``step`` row padding dropped (a view of the message data)."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if h <= 0 or w <= 0 or step < w * pixel_bytes or data.size < step * h:
        raise FrameError(
            f"{what} of {w}x{h} with step {step} needs {step * h} bytes, got {data.size}"
        )
    return data[: step * h].reshape(h, step)[:, : w * pixel_bytes]


def compressed_to_rgb(msg: Any) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a jpeg or png ``sensor_msgs/CompressedImage``."""
    fmt = str(msg.format)
    if "compresseddepth" in fmt.lower():
        raise FrameError(f"compressed depth images ({fmt!r}) are not camera images")
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    try:
        rgb = decode_rgb(data) if data.size else None
    except cv2.error as exc:
        raise FrameError(f"could not decode {fmt!r} CompressedImage: {exc}") from exc
    if rgb is None or rgb.size == 0:
        raise FrameError(
            f"could not decode {fmt!r} CompressedImage of {data.size} bytes "
            "(expected jpeg or png data)"
        )
    return rgb


def decode_rgb(data: np.ndarray) -> np.ndarray | None:
    """(H, W, 3) uint8 RGB of encoded (jpeg, png...) bytes, None if OpenCV cannot decode them.

    The decoder writes RGB itself (no BGR image and colour conversion afterwards).
    """
    image: np.ndarray | None = cv2.imdecode(data, cv2.IMREAD_COLOR_RGB)
    return image


def _camera_info_field(msg: Any, name: str) -> np.ndarray:
    value = getattr(msg, name, None)
    if value is None:
        value = getattr(msg, name.upper())
    return np.asarray(value, dtype=np.float64)


def camera_info_to_model(msg: Any, *, rectified: bool = False) -> CameraModel:
    """The pinhole model of a ``sensor_msgs/CameraInfo`` (ROS 2 ``k``/``d`` or ROS 1 ``K``/``D``).

    ``rectified``: the image is a ``*_rect`` image, whose camera is the projection ``P`` (its
    left 3x3) with no distortion, not the raw sensor's ``K`` and ``D``.
    """
    if rectified:
        P = _camera_info_field(msg, "p").reshape(3, 4)[:, :3]
        if not np.all(np.isfinite(P)) or not np.any(P):
            raise FrameError("camera_info P is empty: the image is not rectified, drop rectified")
        return CameraModel(K=P, width=int(msg.width), height=int(msg.height))
    K = _camera_info_field(msg, "k").reshape(3, 3)
    if not np.all(np.isfinite(K)) or not np.any(K):
        raise FrameError(
            f"camera is uncalibrated: CameraInfo K is {K.reshape(-1).tolist()}; "
            "calibrate the camera or record its calibrated camera_info"
        )
    dist = _camera_info_field(msg, "d")
    return CameraModel(
        K=K,
        width=int(msg.width),
        height=int(msg.height),
        distortion=dist if dist.size else np.zeros(5),
        distortion_model=str(msg.distortion_model) or "plumb_bob",
    )


# --------------------------------------------------------------------------------------------
# builders: FLINT / numpy -> message


def _fields(typestore: Typestore, msgtype: str) -> set[str]:
    return {name for name, _ in typestore.fielddefs[msgtype][1]}


def ns_to_stamp(stamp_ns: int, typestore: Typestore) -> Any:
    """A ``builtin_interfaces/Time`` of a nanosecond stamp."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return typestore.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def header(stamp_ns: int, frame_id: str, typestore: Typestore) -> Any:
    """A ``std_msgs/Header``; ROS 1 typestores get ``seq=0`` (recorders renumber it)."""
    extra = {"seq": 0} if "seq" in _fields(typestore, "std_msgs/msg/Header") else {}
    return typestore.types["std_msgs/msg/Header"](
        stamp=ns_to_stamp(stamp_ns, typestore), frame_id=frame_id, **extra
    )


def _checked(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise FrameError(f"expected a finite 4x4 transform, got {T.tolist()}")
    return T


def _quaternion_msg(R: np.ndarray, typestore: Typestore) -> Any:
    x, y, z, w = matrix_to_quaternion(R)
    return typestore.types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)


def matrix_to_transform(T: np.ndarray, typestore: Typestore) -> Any:
    """A ``geometry_msgs/Transform`` of a finite 4x4 transform."""
    T = _checked(T)
    x, y, z = (float(v) for v in T[:3, 3])
    translation = typestore.types["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)
    return typestore.types["geometry_msgs/msg/Transform"](
        translation=translation, rotation=_quaternion_msg(T, typestore)
    )


def matrix_to_pose(T: np.ndarray, typestore: Typestore) -> Any:
    """A ``geometry_msgs/Pose`` of a finite 4x4 transform."""
    T = _checked(T)
    x, y, z = (float(v) for v in T[:3, 3])
    position = typestore.types["geometry_msgs/msg/Point"](x=x, y=y, z=z)
    return typestore.types["geometry_msgs/msg/Pose"](
        position=position, orientation=_quaternion_msg(T, typestore)
    )


def tf_message(transforms: Sequence[Transform], stamp_ns: int, typestore: Typestore) -> Any:
    """A ``tf2_msgs/TFMessage`` holding every edge, all stamped ``stamp_ns``."""
    stamped = typestore.types["geometry_msgs/msg/TransformStamped"]
    return typestore.types["tf2_msgs/msg/TFMessage"](
        transforms=[
            stamped(
                header=header(stamp_ns, t.parent_frame, typestore),
                child_frame_id=t.child_frame,
                transform=matrix_to_transform(t.matrix, typestore),
            )
            for t in transforms
        ]
    )


def matrix_to_odometry(
    T_odom_base: np.ndarray, stamp_ns: int, odom_frame: str, base_frame: str, typestore: Typestore
) -> Any:
    """A ``nav_msgs/Odometry`` with the pose ``T_odom_base``, zero twist and zero covariance."""
    types = typestore.types
    twist = types["geometry_msgs/msg/Twist"](
        linear=types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        angular=types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
    )
    return types["nav_msgs/msg/Odometry"](
        header=header(stamp_ns, odom_frame, typestore),
        child_frame_id=base_frame,
        pose=types["geometry_msgs/msg/PoseWithCovariance"](
            pose=matrix_to_pose(T_odom_base, typestore), covariance=np.zeros(36)
        ),
        twist=types["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
    )


def _rgb(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise FrameError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.dtype} {rgb.shape}")
    return np.ascontiguousarray(rgb)


def rgb_to_image_msg(rgb: np.ndarray, stamp_ns: int, frame_id: str, typestore: Typestore) -> Any:
    """An ``rgb8`` ``sensor_msgs/Image`` of an (H, W, 3) uint8 image, rows unpadded."""
    rgb = _rgb(rgb)
    h, w = rgb.shape[:2]
    return typestore.types["sensor_msgs/msg/Image"](
        header=header(stamp_ns, frame_id, typestore),
        height=h,
        width=w,
        encoding="rgb8",
        is_bigendian=0,
        step=3 * w,
        data=rgb.reshape(-1),
    )


def rgb_to_compressed_msg(
    rgb: np.ndarray, stamp_ns: int, frame_id: str, typestore: Typestore, fmt: str = "jpeg"
) -> Any:
    """A ``sensor_msgs/CompressedImage`` (``fmt`` "jpeg" or "png") of an (H, W, 3) RGB image."""
    if fmt not in ("jpeg", "png"):
        raise ValueError(f"compressed format must be 'jpeg' or 'png', got {fmt!r}")
    ok, buf = cv2.imencode(
        ".jpg" if fmt == "jpeg" else ".png", cv2.cvtColor(_rgb(rgb), cv2.COLOR_RGB2BGR)
    )
    if not ok:
        raise FrameError(f"OpenCV could not encode the image as {fmt}")
    return typestore.types["sensor_msgs/msg/CompressedImage"](
        header=header(stamp_ns, frame_id, typestore), format=fmt, data=buf.reshape(-1)
    )


def camera_model_to_camera_info(
    camera: CameraModel, stamp_ns: int, frame_id: str, typestore: Typestore
) -> Any:
    """A ``sensor_msgs/CameraInfo`` of a camera model (R identity, P = [K | 0])."""
    upper = "K" in _fields(typestore, "sensor_msgs/msg/CameraInfo")
    P = np.hstack([camera.K, np.zeros((3, 1))])
    arrays = {"d": camera.distortion, "k": camera.K, "r": np.eye(3), "p": P}
    types = typestore.types
    return types["sensor_msgs/msg/CameraInfo"](
        header=header(stamp_ns, frame_id, typestore),
        height=camera.height,
        width=camera.width,
        distortion_model=camera.distortion_model,
        binning_x=0,
        binning_y=0,
        roi=types["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
        **{
            (k.upper() if upper else k): np.asarray(v, dtype=np.float64).reshape(-1)
            for k, v in arrays.items()
        },
    )


def costmap_to_occupancy_grid(costmap: Costmap, typestore: Typestore) -> Any:
    """A ``nav_msgs/OccupancyGrid`` of a costmap: same cells, row 0 (lowest y) first."""
    types = typestore.types
    x, y, z = (float(v) for v in costmap.origin_xyz)
    qx, qy, qz, qw = costmap.origin_quaternion
    origin = types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=x, y=y, z=z),
        orientation=types["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
    )
    info = types["nav_msgs/msg/MapMetaData"](
        map_load_time=ns_to_stamp(costmap.stamp_ns, typestore),
        resolution=float(costmap.resolution),
        width=costmap.width,
        height=costmap.height,
        origin=origin,
    )
    return types["nav_msgs/msg/OccupancyGrid"](
        header=header(costmap.stamp_ns, costmap.frame_id, typestore),
        info=info,
        data=np.ascontiguousarray(costmap.data, dtype=np.int8).reshape(-1),
    )
