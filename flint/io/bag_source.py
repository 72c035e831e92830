"""Replaying recorded ROS bags as FLINT frames.

``BagSource`` reads any bag :func:`~flint.io.bag_reader.open_bag` opens (ROS 1, rosbag2 MCAP or
sqlite3, bare or unfinished ``.mcap``) in two passes: the small messages (camera info, odometry,
tf) first, so every image can then be matched to the camera info and poses around its stamp,
odometry interpolated between the messages before and after it. Calibration is static in
practice, so a camera_info published once (latched) serves every image. Whole-bag problems raise
:class:`SourceError`; a bad frame is skipped, counted in ``stats`` and logged once per reason.
"""

from __future__ import annotations

import functools
import json
import logging
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flint.core.errors import ConfigError, FrameError, SkipFrame, SourceError
from flint.core.interfaces import FrameSource
from flint.core.robot import RobotGeometry
from flint.core.trajectory import Trajectory, nearest
from flint.core.types import CameraModel, Frame
from flint.io import ros_convert as rc
from flint.io.bag_reader import BagLog, Undecodable, bag_storage, is_salvaged, open_bag
from flint.io.ground_truth import GroundTruthMatcher
from flint.io.tf_tree import NoTfPath, TfTree

log = logging.getLogger(__name__)

IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
TF_TOPICS = ("/tf", "/tf_static")


@dataclass
class _Context:
    """What the first pass collects: camera infos, odometry and tf."""

    camera_stamps: np.ndarray
    camera_msgs: list[Any]
    odom: Trajectory | None
    odom_child: str
    tf: TfTree
    ground_offset_m: float = 0.0
    cameras: dict[int, CameraModel | str] = field(default_factory=dict)
    stale_camera_logged: bool = False


def _topic_list(topics: dict[str, str], types: Collection[str]) -> str:
    found = [f"{t} ({m})" for t, m in sorted(topics.items()) if m in types]
    return ", ".join(found) or "none"


@dataclass
class BagSourceConfig:
    path: str
    """A ROS 1 .bag, a rosbag2 directory (MCAP or sqlite3 storage) or a bare .mcap file."""
    image_topic: str = "/camera/image_raw"
    """sensor_msgs/Image or CompressedImage topic (the type is read from the bag)."""
    camera_info_topic: str = "/camera/camera_info"
    """sensor_msgs/CameraInfo topic of that camera."""
    odom_topic: str = "/odom"
    """nav_msgs/Odometry topic of the robot pose; "" takes the pose from tf odom_frame→base_frame."""
    base_frame: str = "base_link"
    """Robot body frame: the camera mount is looked up from here to the image's frame_id."""
    odom_frame: str = "odom"
    """Fixed odometry frame, used when odom_topic is ""."""
    tolerance_s: float = 0.05
    """Largest stamp difference between an image and its poses; camera info further away is
    still used (the latest before the image, else the earliest after): calibration is static."""
    max_frames: int = 0
    """Stop after this many frames (0 = all)."""
    every: int = 1
    """Use every n-th image message; the others are skipped before decoding (training
    subsamples, e.g. ``flint label source.every=2``)."""
    rectified: bool = False
    """The image topic is rectified (``*_rect``): use camera_info's P without distortion."""
    ground_offset_m: float | None = None
    """Height of base_frame above the ground. FLINT's ground plane is z = 0 of base_frame, so a
    base frame above the ground (e.g. a vehicle origin at the roof) is lowered by this much.
    None (default): from the log, the static tf base_frame -> footprint_frame (as ROS robots
    publish base_footprint), else 0."""
    footprint_frame: str = "base_footprint"
    """The frame on the ground under base_frame, read for ground_offset_m when that is None."""
    metadata_topic: str = "/sim/world"
    """std_msgs/String JSON with the log's metadata (flint-sim writes it): its ``robot_geometry``
    becomes :attr:`BagSource.robot_geometry`. A log without the topic is fine ("" = never read)."""
    ground_truth_topics: dict[str, str] = field(default_factory=dict)
    """Single-channel label images to attach as ``Frame.ground_truth[<name>]``, by name →
    topic (e.g. {traversable: /gt/traversable}); matched to the image by header stamp."""


class BagSource(FrameSource):
    """Frames from a recorded bag: images with camera info, camera mount (tf) and robot pose."""

    name = "bag"

    Config = BagSourceConfig

    def __init__(self, config: Any = None) -> None:
        super().__init__(config)
        self.path = Path(self.config.path).expanduser()
        if self.config.tolerance_s < 0 or self.config.max_frames < 0:
            raise ConfigError("source.tolerance_s and source.max_frames must not be negative")
        if self.config.every < 1:
            raise ConfigError(f"source.every must be 1 or more, got {self.config.every}")
        self._tol_ns = round(self.config.tolerance_s * 1e9)
        self._ctx: _Context | None = None
        """The first pass of the last frames() (odometry for future)."""

    def frames(self) -> Iterator[Frame]:
        """Frames in time order; raises SourceError when the bag as a whole is unusable."""
        with open_bag(self.path) as bag:
            image_type = self._check_topics(bag.topics)
            ctx = self._first_pass(bag)
            yield from self._image_frames(bag, image_type, ctx)
        log.info(
            "%s: %d frames, skipped %s", self.path, self.stats.delivered, dict(self.stats.skipped)
        )

    def preflight(self) -> None:
        """The path and the topics, from the bag's index (an interrupted MCAP, which only a
        scan of all its chunks can list, gets the path checks only)."""
        if is_salvaged(bag_storage(self.path)):
            return
        with open_bag(self.path) as bag:
            self._check_topics(bag.topics)

    # --- checks and first pass ----------------------------------------------------------

    def _check_topics(self, topics: dict[str, str]) -> str:
        cfg = self.config
        image_type = topics.get(cfg.image_topic)
        if image_type not in (IMAGE_TYPE, COMPRESSED_TYPE):
            listed = _topic_list(topics, (IMAGE_TYPE, COMPRESSED_TYPE))
            raise SourceError(
                f"{self.path} has no image topic {cfg.image_topic!r}; image topics in the bag: "
                f"{listed}. Choose one with source.image_topic=<topic>"
            )
        if topics.get(cfg.camera_info_topic) != CAMERA_INFO_TYPE:
            raise SourceError(
                f"{self.path} has no CameraInfo topic {cfg.camera_info_topic!r}; CameraInfo topics "
                f"in the bag: {_topic_list(topics, (CAMERA_INFO_TYPE,))}. Choose one with "
                "source.camera_info_topic=<topic>, or record the camera's calibrated camera_info"
            )
        if cfg.odom_topic and topics.get(cfg.odom_topic) != ODOMETRY_TYPE:
            raise SourceError(
                f"{self.path} has no Odometry topic {cfg.odom_topic!r}; Odometry topics in the bag: "
                f"{_topic_list(topics, (ODOMETRY_TYPE,))}. Choose one with source.odom_topic=<topic>, "
                "or source.odom_topic='' to take the pose from tf"
            )
        return str(image_type)

    def _first_pass(self, bag: BagLog) -> _Context:
        cfg = self.config
        cams: list[tuple[int, Any]] = []
        odom_stamps: list[int] = []
        odom_rows: list[tuple[float, ...]] = []
        odom_child = cfg.base_frame
        edges: list[tuple[int, str, str, bool]] = []  # stamp, parent, child, static
        edge_rows: list[tuple[float, ...]] = []
        for topic, _, msg in bag.messages({cfg.camera_info_topic, cfg.odom_topic, *TF_TOPICS}):
            if isinstance(msg, Undecodable):
                log.warning(
                    "%s: ignoring an undecodable message on %s: %s", self.path, topic, msg.error
                )
            elif topic == cfg.camera_info_topic:
                cams.append((rc.stamp_to_ns(msg.header.stamp), msg))
            elif topic == cfg.odom_topic:
                pose = msg.pose.pose
                odom_stamps.append(rc.stamp_to_ns(msg.header.stamp))
                odom_rows.append(rc.transform_row(pose.position, pose.orientation))
                odom_child = msg.child_frame_id.lstrip("/") or cfg.base_frame
            else:
                static = topic == "/tf_static"
                for ts in msg.transforms:
                    stamp, parent, child, row = rc.transform_stamped_row(ts)
                    edges.append((stamp, parent, child, static))
                    edge_rows.append(row)
        # the poses of the whole log in one vectorised pass; non-finite odometry stays NaN (its
        # first frame's skip warns), a non-finite tf edge is left out with one warning
        odom_poses, _ = rc.transform_rows(odom_rows)
        tf, bad_tf = _tf_tree(edges, edge_rows)
        self._warn_non_finite(bad_tf)
        if not cams:
            raise SourceError(
                f"{self.path} has no messages on {cfg.camera_info_topic!r}; record the camera's "
                "calibrated camera_info or choose another source.camera_info_topic"
            )
        cams.sort(key=lambda c: c[0])
        odom = Trajectory(odom_stamps, odom_poses) if cfg.odom_topic else None
        stamps = np.array([s for s, _ in cams], dtype=np.int64)
        ctx = _Context(stamps, [m for _, m in cams], odom, odom_child, tf)
        ctx.ground_offset_m = self._ground_offset(tf)
        self._ctx = ctx
        return ctx

    def _ground_offset(self, tf: TfTree) -> float:
        """The configured ground offset, else the static base_frame -> footprint_frame height."""
        cfg = self.config
        if cfg.ground_offset_m is not None:
            return float(cfg.ground_offset_m)
        try:
            T = tf.lookup(cfg.base_frame, cfg.footprint_frame, 0, self._tol_ns)
        except (NoTfPath, SkipFrame):
            return 0.0
        offset = -float(T[2, 3])
        log.info(
            "%s: ground %.4f m below %s (tf to %s)",
            self.path,
            offset,
            cfg.base_frame,
            cfg.footprint_frame,
        )
        return offset

    @functools.cached_property
    def metadata(self) -> dict[str, Any]:
        """The log's metadata JSON (``metadata_topic``), {} when the log has none; read once."""
        topic = self.config.metadata_topic
        if not topic:
            return {}
        with open_bag(self.path) as bag:
            if topic not in bag.topics:
                return {}
            for _, _, msg in bag.messages({topic}):
                if isinstance(msg, Undecodable):
                    raise SourceError(f"{self.path}: unreadable metadata on {topic}: {msg.error}")
                try:
                    data = json.loads(msg.data)
                except (AttributeError, ValueError) as exc:
                    raise SourceError(f"{self.path}: {topic} is not JSON text: {exc}") from exc
                return data if isinstance(data, dict) else {}
        return {}

    @property
    def robot_geometry(self) -> RobotGeometry | None:
        """The robot geometry recorded in the log's metadata, None if it records none."""
        values = self.metadata.get("robot_geometry")
        return RobotGeometry.from_dict(values) if isinstance(values, dict) else None

    def expected_frames(self) -> int | None:
        """Image messages in the bag (after ``every`` and ``max_frames``), from its index; None
        for an unfinished MCAP (its index is gone)."""
        with open_bag(self.path) as bag:
            count = getattr(bag, "count", None)
            if count is None:
                return None
            n = -(-int(count(self.config.image_topic)) // self.config.every)
        return min(n, self.config.max_frames) if self.config.max_frames else n

    def future(self, stamp_ns: int, horizon_s: float, step_s: float = 0.05) -> Trajectory:
        """The base poses in odom from ``stamp_ns`` to ``stamp_ns + horizon_s`` every ``step_s``
        (lowered to the ground like the frames' base); only while frames() runs or after it.
        Raises :class:`SkipFrame` when the log ends before the horizon."""
        ctx = self._ctx
        if ctx is None:
            raise SourceError("the future poses need the log's odometry: iterate frames() first")
        if ctx.odom is not None and stamp_ns + round(horizon_s * 1e9) > ctx.odom.stamps[-1]:
            raise SkipFrame("log ends before the horizon", f"{horizon_s} s after {stamp_ns} ns")
        stamps = stamp_ns + np.round(np.arange(0.0, horizon_s + 1e-9, step_s) * 1e9).astype(int)
        poses = np.stack([self._pose(ctx, int(t)) for t in stamps])
        return Trajectory(stamps, poses @ np.linalg.inv(_ground_under(ctx.ground_offset_m)))

    def future_poses(self, stamp_ns: int, horizon_s: float, step_s: float = 0.05) -> np.ndarray:
        """(N, 4, 4): the poses of :meth:`future`."""
        return self.future(stamp_ns, horizon_s, step_s).poses

    def odometry(self) -> Trajectory | None:
        """The whole odometry track (lowered to the ground), once frames() has started."""
        ctx = self._ctx
        if ctx is None or ctx.odom is None:
            return None
        return ctx.odom.transformed(np.linalg.inv(_ground_under(ctx.ground_offset_m)))

    def _warn_non_finite(self, bad_tf: list[str]) -> None:
        """One warning for every non-finite tf edge of the log, not one per message (NaN
        odometry is warned about once by the skip of the first frame it makes unusable)."""
        if bad_tf:
            log.warning(
                "%s: ignored %d non-finite tf edge(s); the first: %s",
                self.path,
                len(bad_tf),
                bad_tf[0],
            )

    # --- second pass: one frame per image ------------------------------------------------

    def _image_frames(self, bag: BagLog, image_type: str, ctx: _Context) -> Iterator[Frame]:
        last_stamp: int | None = None
        for seq, (msg, labels) in enumerate(self._images(bag)):
            if seq % self.config.every:
                continue
            try:
                frame = self._frame(msg, image_type == COMPRESSED_TYPE, ctx, last_stamp, seq)
                frame.ground_truth = self._ground_truth(labels, frame.image.shape[:2])
            except SkipFrame as skip:
                self._skip(skip)
                continue
            last_stamp = frame.stamp_ns
            self.stats.delivered += 1
            yield frame
            if self.stats.delivered == self.config.max_frames:
                return

    def _images(self, bag: BagLog) -> Iterator[tuple[Any, dict[str, Any]]]:
        """(image message, {name: label message}) in log order; no labels unless configured."""
        gt_topics = {t: n for n, t in self.config.ground_truth_topics.items()}
        if not gt_topics:
            for _, _, msg in bag.messages({self.config.image_topic}):
                yield msg, {}
            return
        matcher = GroundTruthMatcher(len(gt_topics))
        for topic, _, msg in bag.messages({self.config.image_topic, *gt_topics}):
            if isinstance(msg, Undecodable):
                if topic == self.config.image_topic:
                    yield msg, {}
                continue
            if topic == self.config.image_topic:
                yield from matcher.add_image(msg)
            else:
                yield from matcher.add_label(gt_topics[topic], msg)
        yield from matcher.flush()

    def _frame(
        self, msg: Any, compressed: bool, ctx: _Context, last_stamp: int | None, seq: int
    ) -> Frame:
        if isinstance(msg, Undecodable):
            raise SkipFrame("undecodable message", msg.error)
        stamp = rc.stamp_to_ns(msg.header.stamp)
        if last_stamp is not None and stamp < last_stamp:
            raise SkipFrame("timestamp went backwards", f"{stamp} ns after {last_stamp} ns")
        frame_id = msg.header.frame_id.lstrip("/")
        T_base_camera = self._tf(ctx.tf, self.config.base_frame, frame_id, stamp)
        T_odom_base = self._pose(ctx, stamp)
        if ctx.ground_offset_m:
            T_base_camera, T_odom_base = _lower_base(
                ctx.ground_offset_m, T_base_camera, T_odom_base
            )
        camera = self._camera(ctx, stamp)
        image = _decode(msg, compressed)
        try:
            return Frame(stamp, image, camera, T_base_camera, T_odom_base, frame_id, seq)
        except FrameError as exc:
            raise SkipFrame("image does not match camera_info", str(exc)) from exc

    def _ground_truth(
        self, labels: dict[str, Any], shape: tuple[int, ...]
    ) -> dict[str, np.ndarray]:
        wanted = self.config.ground_truth_topics
        if len(labels) < len(wanted):
            missing = sorted(set(wanted) - set(labels))
            raise SkipFrame("no ground truth with the image's stamp", ", ".join(missing))
        out = {}
        for name, label_msg in labels.items():
            try:
                out[name] = rc.label_image_to_array(label_msg)
            except FrameError as exc:
                raise SkipFrame("unusable ground-truth image", str(exc)) from exc
            if out[name].shape != shape:
                raise SkipFrame("ground truth does not match the image size", name)
        return out

    def _tf(self, tf: TfTree, target: str, source: str, stamp: int) -> np.ndarray:
        try:
            return tf.lookup(target, source, stamp, self._tol_ns)
        except NoTfPath as exc:
            raise SourceError(
                f"{self.path} has no tf path from {target!r} to {source!r}; the tf tree has frames: "
                f"{', '.join(tf.frames()) or 'none'}. Record /tf_static with the camera mount, "
                "or set source.base_frame / source.odom_frame to frames of that tree"
            ) from exc

    def _pose(self, ctx: _Context, stamp: int) -> np.ndarray:
        cfg = self.config
        if ctx.odom is None:
            return self._tf(ctx.tf, cfg.odom_frame, cfg.base_frame, stamp)
        T_odom_child = ctx.odom.at(stamp, self._tol_ns)
        if ctx.odom_child == cfg.base_frame:
            return T_odom_child
        return T_odom_child @ self._tf(ctx.tf, ctx.odom_child, cfg.base_frame, stamp)

    def _camera(self, ctx: _Context, stamp: int) -> CameraModel:
        i = self._camera_index(ctx, stamp)
        if i not in ctx.cameras:
            try:
                ctx.cameras[i] = rc.camera_info_to_model(
                    ctx.camera_msgs[i], rectified=self.config.rectified
                )
            except FrameError as exc:
                ctx.cameras[i] = str(exc)
        camera = ctx.cameras[i]
        if isinstance(camera, str):
            raise SkipFrame("invalid camera_info", camera)
        return camera

    def _camera_index(self, ctx: _Context, stamp: int) -> int:
        """The camera_info nearest ``stamp`` within tolerance, else the latest before it, else the
        earliest after it: calibration is static, so a latched camera_info serves every image."""
        i = nearest(ctx.camera_stamps, stamp, self._tol_ns)
        if i is not None:
            return i
        i = max(int(np.searchsorted(ctx.camera_stamps, stamp, side="right")) - 1, 0)
        if not ctx.stale_camera_logged:
            ctx.stale_camera_logged = True
            log.info(
                "%s: no camera_info within %g s of the image at %d ns; using the one stamped %d ns "
                "(calibration is taken as static; later such frames are not logged)",
                self.path,
                self.config.tolerance_s,
                stamp,
                ctx.camera_stamps[i],
            )
        return i

    def _skip(self, skip: SkipFrame) -> None:
        self.stats.skip(skip.reason)
        if self.stats.skipped[skip.reason] == 1:
            log.warning(
                "%s: skipping frame (%s); later frames skipped for this reason are only counted",
                self.path,
                skip,
            )


def _lower_base(
    offset_m: float, T_base_camera: np.ndarray, T_odom_base: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Re-express camera mount and pose in a frame ``offset_m`` below base_frame (on the ground)."""
    T_ground_base = _ground_under(offset_m)
    return T_ground_base @ T_base_camera, T_odom_base @ np.linalg.inv(T_ground_base)


def _ground_under(offset_m: float) -> np.ndarray:
    """T_ground_base: base_frame as seen from the ground ``offset_m`` below it."""
    T = np.eye(4)
    T[2, 3] = offset_m
    return T


def _tf_tree(
    edges: list[tuple[int, str, str, bool]], rows: list[tuple[float, ...]]
) -> tuple[TfTree, list[str]]:
    """The tf tree of a log's edges in log order, and why each edge left out was unusable."""
    tf = TfTree()
    matrices, errors = rc.transform_rows(rows)
    for i, (stamp, parent, child, static) in enumerate(edges):
        if i not in errors:
            tf.add(stamp, rc.Transform(parent, child, matrices[i]), static)
    tf.finish()
    return tf, list(errors.values())


def _decode(msg: Any, compressed: bool) -> np.ndarray:
    if compressed:
        try:
            return rc.compressed_to_rgb(msg)
        except FrameError as exc:
            raise SkipFrame("undecodable compressed image", str(exc)) from exc
    try:
        return rc.image_to_rgb(msg)
    except FrameError as exc:
        supported = str(msg.encoding).lower() in rc.SUPPORTED_ENCODINGS
        reason = "malformed image" if supported else f"unsupported encoding {msg.encoding}"
        raise SkipFrame(reason, str(exc)) from exc
