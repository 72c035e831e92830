"""sink=dds and source=dds against a ROS 2 stand-in in another process, over real DDS on loopback.

The peer process knows nothing of FLINT: it declares the ROS 2 message types by hand, as IDL
generated from the ROS .msg files would, and decodes with cyclonedds' own CDR codec, so the
tests check FLINT's wire format, type names, QoS and type hash against an independent side.
Every test runs on its own DDS domain, on the loopback interface only (CYCLONEDDS_URI).
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import random
import re
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

pytest.importorskip(
    "cyclonedds", reason="sink=dds/source=dds need cyclonedds (pip install cyclonedds)"
)

from flint.config import compose_config
from flint.core.ipm import GridSpec
from flint.core.pipeline import Pipeline
from flint.core.registry import Registry
from flint.core.types import Costmap, Estimate, Frame
from flint.io import ros_convert as rc
from flint.io.dds import DdsSink, DdsSource
from flint.io.dds_types import (
    dds_topic_name,
    dds_type_name,
    plain_struct,
    type_hash_user_data,
    wire_type,
)
from flint.io.ros_topics import jazzy_typestore
from flint.testing import (
    Emitted,
    FakeBackbone,
    ListFrameSource,
    RecordingSink,
    check_sink,
    forward_camera,
    make_frame,
    random_head,
)

TS = jazzy_typestore()
GRID = GridSpec(resolution=0.25, x_max=4.0, y_min=-2.0, y_max=2.0, max_range=4.0)
LOOPBACK = (
    '<CycloneDDS><Domain Id="any"><General><Interfaces><NetworkInterface name="lo"/></Interfaces>'
    "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto"
    "</ParticipantIndex><MaxAutoParticipantIndex>16</MaxAutoParticipantIndex><Peers>"
    '<Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>'
)
_DOMAINS = itertools.count(random.SystemRandom().randrange(1, 170))
T0_NS = 1_700_000_000 * 10**9

# The ROS 2 stand-in. Types written out as `idlc -l py` makes them from the ROS 2 .idl files.
PEER = r"""
import json, sys, time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as t
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32
    nanosec: t.uint32

@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str

@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: t.float64
    y: t.float64
    z: t.float64

@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: t.float64
    y: t.float64
    z: t.float64

@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: t.float64
    y: t.float64
    z: t.float64
    w: t.float64

@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion

@dataclass
class MapMetaData(IdlStruct, typename="nav_msgs::msg::dds_::MapMetaData_"):
    map_load_time: Time
    resolution: t.float32
    width: t.uint32
    height: t.uint32
    origin: Pose

@dataclass
class OccupancyGrid(IdlStruct, typename="nav_msgs::msg::dds_::OccupancyGrid_"):
    header: Header
    info: MapMetaData
    data: t.sequence[t.int8]

@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header
    height: t.uint32
    width: t.uint32
    encoding: str
    is_bigendian: t.uint8
    step: t.uint32
    data: t.sequence[t.uint8]

@dataclass
class RegionOfInterest(IdlStruct, typename="sensor_msgs::msg::dds_::RegionOfInterest_"):
    x_offset: t.uint32
    y_offset: t.uint32
    height: t.uint32
    width: t.uint32
    do_rectify: bool

@dataclass
class CameraInfo(IdlStruct, typename="sensor_msgs::msg::dds_::CameraInfo_"):
    header: Header
    height: t.uint32
    width: t.uint32
    distortion_model: str
    d: t.sequence[t.float64]
    k: t.array[t.float64, 9]
    r: t.array[t.float64, 9]
    p: t.array[t.float64, 12]
    binning_x: t.uint32
    binning_y: t.uint32
    roi: RegionOfInterest

@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3
    rotation: Quaternion

@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header
    child_frame_id: str
    transform: Transform

@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: t.sequence[TransformStamped]


def qos(reliable, transient_local, depth):
    return Qos(
        Policy.Reliability.Reliable(duration(seconds=1)) if reliable else Policy.Reliability.BestEffort,
        Policy.Durability.TransientLocal if transient_local else Policy.Durability.Volatile,
        Policy.History.KeepLast(depth),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )

NAV2 = qos(True, True, 1)  # nav2_costmap_2d StaticLayer, map_subscribe_transient_local


def ns(stamp):
    return stamp.sec * 10**9 + stamp.nanosec

def header(stamp, frame):
    return Header(Time(stamp // 10**9, stamp % 10**9), frame)

def grid_dict(g):
    o = g.info.origin
    return {
        "stamp": ns(g.header.stamp), "frame_id": g.header.frame_id, "width": g.info.width,
        "height": g.info.height, "resolution": g.info.resolution,
        "origin": [o.position.x, o.position.y, o.position.z],
        "quaternion": [o.orientation.x, o.orientation.y, o.orientation.z, o.orientation.w],
        "data": list(g.data),
    }

def matched_writers(reader):
    out = []
    for handle in reader.get_matched_publications():
        ep = reader.get_matched_publication_data(handle)
        user = ep.qos[Policy.Userdata].data.decode() if Policy.Userdata in ep.qos else ""
        out.append({"type_name": ep.type_name, "topic": ep.topic_name, "user_data": user})
    return out

UNTIL_GONE = -2  # collect until FLINT's writer is gone (the run ended), then drain

def take_grids(reader, grids, marker):
    for g in reader.take(N=16):
        if isinstance(g, OccupancyGrid):
            grids.append(grid_dict(g))
            if marker:
                Path(marker).touch()
            yield grids[-1]

def collect(reader, until, deadline, grids, marker=None):
    matched = False
    while time.monotonic() < deadline:
        for g in take_grids(reader, grids, marker):
            if until == -1 or g["stamp"] == until:
                return
        if until == UNTIL_GONE:
            if reader.get_matched_publications():
                matched = True
            elif matched or grids:
                time.sleep(0.1)
                list(take_grids(reader, grids, marker))
                return
        time.sleep(0.01)

def subscribe(plan, dp, ready):
    reader = DataReader(dp, Topic(dp, "rt/flint/costmap", OccupancyGrid), qos=NAV2)
    ready()
    grids = []
    collect(reader, plan["until"], time.monotonic() + plan["timeout"], grids, plan.get("marker"))
    return {"grids": grids, "writers": matched_writers(reader)}

def transform(parent, child, stamp, xyz, quat):
    return TransformStamped(header(stamp, parent), child, Transform(Vector3(*xyz), Quaternion(*quat)))

def pattern(i, w, h):
    return ((np.arange(h * w * 3).reshape(h, w, 3) * (i + 1)) % 251).astype(np.uint8)

def wait_matched(writers, deadline):
    while time.monotonic() < deadline:
        if all(w.get_matched_subscriptions() for w in writers):
            return True
        time.sleep(0.02)
    return False

def camera(plan, dp, ready):
    w, h, n = plan["width"], plan["height"], plan["n"]
    image = DataWriter(dp, Topic(dp, "rt/camera/image_raw", Image), qos=qos(True, False, n))
    info = DataWriter(dp, Topic(dp, "rt/camera/camera_info", CameraInfo), qos=qos(True, False, 5))
    tf = DataWriter(dp, Topic(dp, "rt/tf", TFMessage), qos=qos(True, False, 100))
    static = DataWriter(dp, Topic(dp, "rt/tf_static", TFMessage), qos=qos(True, True, 1))
    costmaps = DataReader(dp, Topic(dp, "rt/flint/costmap", OccupancyGrid), qos=NAV2)
    ready()
    deadline = time.monotonic() + plan["timeout"]
    matched = wait_matched([image, info, tf, static], deadline)
    static.write(TFMessage([transform("base_link", "camera_optical", 0, *plan["mount"])]))
    time.sleep(0.2)
    t0 = time.monotonic()
    for i, (stamp, (x, y, yaw)) in enumerate(zip(plan["stamps"], plan["poses"])):
        quat = (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))
        tf.write(TFMessage([transform("odom", "base_link", stamp, (x, y, 0.0), quat)]))
        info.write(CameraInfo(header(stamp, "camera_optical"), h, w, "plumb_bob", [0.0] * 5,
                              plan["K"], [1.0, 0, 0, 0, 1, 0, 0, 0, 1], plan["K"][:3] + [0.0] + plan["K"][3:6] + [0.0] + plan["K"][6:] + [0.0],
                              0, 0, RegionOfInterest(0, 0, 0, 0, False)))
        image.write(Image(header(stamp, "camera_optical"), h, w, "rgb8", 0, 3 * w, pattern(i, w, h).tobytes()))
        time.sleep(plan["period"])
    publish_s = time.monotonic() - t0
    grids = []
    if plan["costmaps"]:
        collect(costmaps, plan.get("until", plan["stamps"][-1]), deadline, grids)
    return {"matched": matched, "publish_s": publish_s, "costmap_stamps": [g["stamp"] for g in grids],
            "costmaps": grids}

plan = json.loads(Path(sys.argv[2]).read_text())
out = Path(sys.argv[3])
dp = DomainParticipant(plan["domain"])
result = {"subscribe": subscribe, "camera": camera}[sys.argv[1]](plan, dp, lambda: out.with_suffix(".ready").touch())
out.write_text(json.dumps(result))
"""


@pytest.fixture
def domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """A DDS domain of this test alone, on loopback, for this process and its peers."""
    monkeypatch.setenv("CYCLONEDDS_URI", LOOPBACK)
    return next(_DOMAINS)


class Peer:
    """The ROS 2 stand-in running one job (``subscribe`` or ``camera``) in a subprocess."""

    def __init__(self, job: str, plan: dict[str, Any], tmp_path: Path) -> None:
        script, plan_file = tmp_path / "peer.py", tmp_path / f"{job}.json"
        script.write_text(PEER)
        plan_file.write_text(json.dumps(plan))
        self.out = tmp_path / f"{job}-result.json"
        env = {**os.environ, "CYCLONEDDS_URI": LOOPBACK}
        self.proc = subprocess.Popen(
            [sys.executable, str(script), job, str(plan_file), str(self.out)],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self._wait_ready(20.0)

    def _wait_ready(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not self.out.with_suffix(".ready").exists():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.result(1.0)
            time.sleep(0.02)

    def result(self, timeout_s: float = 30.0) -> dict[str, Any]:
        try:
            _, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
            pytest.fail(f"DDS peer did not finish in {timeout_s} s: {err[-2000:]}")
        assert self.proc.returncode == 0 and self.out.exists(), f"DDS peer failed: {err[-3000:]}"
        return dict(json.loads(self.out.read_text()))


def pose(x: float, y: float, yaw: float) -> np.ndarray:
    T = np.eye(4)
    T[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    T[:2, 3] = (x, y)
    return T


def pipeline(*sinks: Any, process_delay_s: float = 0.0) -> Pipeline:
    backbone = FakeBackbone()
    pipe = Pipeline(backbone, {"h": random_head(backbone)}, GRID, list(sinks))
    if process_delay_s:
        original = pipe.process

        def slow(frames: Any, *rest: Any) -> Any:
            time.sleep(process_delay_s)
            return original(frames, *rest)

        pipe.process = slow  # type: ignore[method-assign]
    return pipe


def frames(n: int) -> list[Frame]:
    return [
        make_frame(T0_NS + i * 10**8, T_odom_base=pose(0.5 * i, 0.1 * i, 0.2 * i), seed=i)
        for i in range(n)
    ]


def assert_same_grid(got: dict[str, Any], costmap: Costmap) -> None:
    assert got["stamp"] == costmap.stamp_ns
    assert got["frame_id"] == costmap.frame_id == "odom"
    assert (got["width"], got["height"]) == (costmap.width, costmap.height)
    assert got["resolution"] == pytest.approx(costmap.resolution)
    assert got["origin"] == pytest.approx(list(costmap.origin_xyz))
    assert got["quaternion"] == pytest.approx(list(costmap.origin_quaternion))
    np.testing.assert_array_equal(np.asarray(got["data"], np.int8), costmap.data.reshape(-1))


def wait_for(condition: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


class PacedSource(ListFrameSource):
    """Replays frames once the sink has a subscriber, one per ``period_s``."""

    def __init__(self, frames: list[Frame], sink: DdsSink, period_s: float) -> None:
        super().__init__(frames)
        self.sink, self.period_s = sink, period_s

    def frames(self) -> Iterator[Frame]:
        assert wait_for(lambda: self.sink.subscriber_count("/flint/costmap") > 0, 20.0)
        for frame in super().frames():
            yield frame
            time.sleep(self.period_s)


# --- wire format -----------------------------------------------------------------------------


def messages() -> dict[str, Any]:
    est = pipeline().process(frames(1))[0]
    frame = est.frame
    return {
        "nav_msgs/msg/OccupancyGrid": rc.costmap_to_occupancy_grid(est.costmaps["h"], TS),
        "sensor_msgs/msg/Image": rc.rgb_to_image_msg(frame.image, frame.stamp_ns, "cam", TS),
        "sensor_msgs/msg/CompressedImage": rc.rgb_to_compressed_msg(frame.image, 5, "cam", TS),
        "sensor_msgs/msg/CameraInfo": rc.camera_model_to_camera_info(frame.camera, 5, "cam", TS),
        "tf2_msgs/msg/TFMessage": rc.tf_message(
            [rc.Transform("base_link", "cam", frame.T_base_camera)], 5, TS
        ),
    }


@pytest.mark.parametrize("msgtype", list(messages()))
def test_wire_bytes_equal_cyclonedds_own_cdr_of_the_same_ros2_type(msgtype: str) -> None:
    msg = messages()[msgtype]
    wire = wire_type(msgtype, TS)(msg).serialize()
    plain = plain_struct(msgtype, TS)
    decoded = plain.deserialize(wire)
    assert decoded.serialize() == wire, "cyclonedds re-encodes FLINT's bytes identically"
    assert wire[:4] == b"\x00\x01\x00\x00", "plain CDR (XCDR1), little endian"
    padded = decoded.serialize() + b"\x00" * (-len(wire) % 4)
    again = wire_type(msgtype, TS).deserialize(padded).msg
    assert bytes(TS.serialize_cdr(again, msgtype)) == wire
    assert plain.__idl_typename__ == dds_type_name(msgtype)


def test_names_and_type_hash_follow_ros2_jazzy() -> None:
    assert dds_type_name("nav_msgs/msg/OccupancyGrid") == "nav_msgs::msg::dds_::OccupancyGrid_"
    assert dds_topic_name("/flint/costmap") == "rt/flint/costmap"
    user_data = type_hash_user_data("nav_msgs/msg/OccupancyGrid", TS).decode()
    assert re.fullmatch(r"typehash=RIHS01_[0-9a-f]{64};", user_data)
    assert user_data == f"typehash={TS.hash_rihs01('nav_msgs/msg/OccupancyGrid')};"


def test_conf_takes_the_domain_from_ros_domain_id(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    reg = Registry.load()
    cfg = compose_config(
        reg, "run", ["source=dds", "sink=[mcap,dds]", "+head=mlp", "head.mlp.checkpoint=x"]
    )
    assert reg.create("sink", "dds", cfg.sink.dds).config.domain_id == 42
    assert reg.create("source", "dds", cfg.source).config.domain_id == 42


# --- sink=dds --------------------------------------------------------------------------------


class PacedSink(DdsSink):
    """The DDS sink, pausing after each write like a camera-paced run, so a depth-1 (Nav2)
    subscriber takes every grid before the next replaces it."""

    def write(self, estimate: Estimate) -> None:
        super().write(estimate)
        time.sleep(0.1)


def test_dds_sink_meets_the_sink_contract(domain: int, tmp_path: Path) -> None:
    estimates = pipeline().process(frames(3))
    last = estimates[-1].frame.stamp_ns
    peer = Peer("subscribe", {"domain": domain, "until": last, "timeout": 30}, tmp_path)
    sink = PacedSink(DdsSink.Config(domain_id=domain, max_age_s=0.0))

    def read_back() -> list[Emitted]:
        return [
            Emitted(
                g["stamp"], "h", np.asarray(g["data"], np.int8).reshape(g["height"], g["width"])
            )
            for g in peer.result()["grids"]
        ]

    check_sink(sink, estimates, read_back, ready=lambda: time.sleep(1.0))  # discovery on loopback
    assert sink.published == {"costmap": 3, "overlay": 3, "unknown": 1}, "and the closing grid"


def test_subscriber_in_another_process_gets_exactly_the_pipelines_costmaps(
    domain: int, tmp_path: Path
) -> None:
    replay = frames(4)
    peer = Peer(
        "subscribe", {"domain": domain, "until": replay[-1].stamp_ns, "timeout": 30}, tmp_path
    )
    sink, recording = DdsSink(DdsSink.Config(domain_id=domain, max_age_s=0.0)), RecordingSink()
    summary = pipeline(sink, recording).run(PacedSource(replay, sink, 0.1))
    got = peer.result()["grids"]
    produced = {e.frame.stamp_ns: e.costmaps["h"] for e in recording.estimates}
    assert summary.frames == 4 and len(produced) == 4
    assert got and got[-1]["stamp"] == replay[-1].stamp_ns, "the last grid must arrive"
    stamps = [g["stamp"] for g in got]
    assert stamps == sorted(set(stamps)) and set(stamps) <= set(produced)
    for g in got:
        assert_same_grid(g, produced[g["stamp"]])
    assert "sink:dds" in summary.stages_ms, "the pipeline times the synchronous publish"


def test_late_subscriber_gets_the_last_grid_with_ros2_type_name_and_hash(
    domain: int, tmp_path: Path
) -> None:
    pipe = pipeline()
    estimates = pipe.process(frames(3))
    sink = DdsSink(DdsSink.Config(domain_id=domain, max_age_s=0.0))
    with sink:
        for est in estimates:
            sink.write(est)
        result = Peer(
            "subscribe", {"domain": domain, "until": -1, "timeout": 20}, tmp_path
        ).result()
    assert len(result["grids"]) == 1, "keep last 1: only the newest grid is latched"
    assert_same_grid(result["grids"][0], estimates[-1].costmaps["h"])
    (writer,) = result["writers"]
    assert writer["type_name"] == "nav_msgs::msg::dds_::OccupancyGrid_"
    assert writer["topic"] == "rt/flint/costmap"
    assert writer["user_data"] == type_hash_user_data("nav_msgs/msg/OccupancyGrid", TS).decode()


def test_stale_sink_latches_unknown_not_the_old_free_space(domain: int, tmp_path: Path) -> None:
    est = pipeline().process(frames(1))[0]
    fresh = est.costmaps["h"]
    assert (fresh.data >= 0).any(), "the fresh grid has known cells"
    sink = DdsSink(DdsSink.Config(domain_id=domain, max_age_s=0.2))
    with sink:
        sink.write(est)
        assert wait_for(lambda: sink.published["unknown"] == 1, 5.0)
        result = Peer(
            "subscribe", {"domain": domain, "until": -1, "timeout": 20}, tmp_path
        ).result()
    (grid,) = result["grids"]
    assert set(grid["data"]) == {-1}
    assert (grid["width"], grid["height"], grid["origin"]) == (
        fresh.width,
        fresh.height,
        pytest.approx(list(fresh.origin_xyz)),
    )
    assert grid["stamp"] == fresh.stamp_ns + 1, "just after the grid it replaces"


# --- source=dds ------------------------------------------------------------------------------

MOUNT_XYZ, MOUNT_QUAT = (0.3, 0.0, 0.8), (-0.5, 0.5, -0.5, 0.5)


def camera_plan(domain: int, n: int, period_s: float, costmaps: bool) -> dict[str, Any]:
    """What the camera peer publishes; with ``costmaps`` it then waits for the last costmap."""
    cam, _ = forward_camera()
    return {
        "domain": domain,
        "n": n,
        "period": period_s,
        "width": cam.width,
        "height": cam.height,
        "K": cam.K.reshape(-1).tolist(),
        "mount": [MOUNT_XYZ, MOUNT_QUAT],
        "stamps": [T0_NS + i * 50_000_000 for i in range(n)],
        "poses": [[0.2 * i, 0.05 * i, 0.1 * i] for i in range(n)],
        "timeout": 30,
        "costmaps": costmaps,
    }


def pattern(i: int, w: int, h: int) -> np.ndarray:
    return ((np.arange(h * w * 3).reshape(h, w, 3) * (i + 1)) % 251).astype(np.uint8)


def dds_source(domain: int, idle_timeout_s: float) -> DdsSource:
    return DdsSource(
        DdsSource.Config(domain_id=domain, idle_timeout_s=idle_timeout_s, tf_tolerance_s=0.5)
    )


def test_source_frames_from_another_process_become_published_costmaps(
    domain: int, tmp_path: Path
) -> None:
    plan = {**camera_plan(domain, 4, 0.3, costmaps=True), "until": -2}
    peer = Peer("camera", plan, tmp_path)
    recording = RecordingSink()
    sink = DdsSink(DdsSink.Config(domain_id=domain, max_age_s=0.0))
    source = dds_source(domain, 10.0)
    summary = pipeline(recording, sink).run(source, max_frames=4)
    result = peer.result()
    assert result["matched"], "the peer's writers never matched FLINT's readers"
    assert summary.frames == 4, f"skipped: {dict(source.stats.skipped)}"
    cam, _ = forward_camera()
    mount = rc.transform_to_matrix(_vec3(MOUNT_XYZ), _quat(MOUNT_QUAT))
    for i, est in enumerate(recording.estimates):
        f = est.frame
        assert f.stamp_ns == plan["stamps"][i]
        np.testing.assert_array_equal(f.image, pattern(i, cam.width, cam.height))
        np.testing.assert_allclose(f.camera.K, cam.K)
        np.testing.assert_allclose(f.T_base_camera, mount, atol=1e-12)
        assert f.T_odom_base is not None
        np.testing.assert_allclose(f.T_odom_base, pose(*plan["poses"][i]), atol=1e-9)
        assert est.costmaps["h"].frame_id == "odom"
    *fresh, closing = result["costmaps"]  # depth 1: what the peer took while FLINT ran, if any
    assert {g["stamp"] for g in fresh} <= set(plan["stamps"])
    assert closing["stamp"] == plan["stamps"][-1] + 1, "the run ends replacing the last costmap"
    assert set(closing["data"]) == {-1}


def test_burst_faster_than_the_backbone_drops_old_frames_never_queues(
    domain: int, tmp_path: Path
) -> None:
    plan = camera_plan(domain, 30, 0.0, costmaps=False)
    peer = Peer("camera", plan, tmp_path)
    recording = RecordingSink()
    source = dds_source(domain, 1.5)
    delay = 0.2
    summary = pipeline(recording, process_delay_s=delay).run(source)
    result = peer.result()
    stamps = [e.frame.stamp_ns for e in recording.estimates]
    assert stamps and stamps[-1] == plan["stamps"][-1], "the newest frame is always processed"
    assert stamps == sorted(set(stamps)), "frames come in time order"
    assert summary.dropped > 0 and summary.frames < 30
    assert summary.frames + summary.dropped + sum(summary.skipped.values()) <= 30
    assert summary.frames <= result["publish_s"] / delay + 3, "a queue would process them all"


def _vec3(xyz: tuple[float, float, float]) -> Any:
    return TS.types["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2])


def _quat(q: tuple[float, float, float, float]) -> Any:
    return TS.types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])


def test_source_close_stops_the_reader_thread(domain: int) -> None:
    source = dds_source(domain, 0.0)
    stream = source.frames()
    done = threading.Event()

    def consume() -> None:
        list(stream)
        done.set()

    threading.Thread(target=consume, daemon=True).start()
    assert wait_for(lambda: source._thread is not None, 5.0)
    source.close()
    assert done.wait(3.0), "frames() must end when the source is closed"
    assert source._thread is None


# --- stopping: the last free space never outlives a run ---------------------------------------


def run_cli(args: list[str], **popen: Any) -> subprocess.Popen[str]:
    """``flint run`` in its own process, DDS on loopback like the peers."""
    env = {**os.environ, "CYCLONEDDS_URI": LOOPBACK}
    cmd = [sys.executable, "-m", "flint.cli", "run", *args]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, **popen)


def cli_head(path: Path) -> Path:
    """An untrained head for the CLI's default backbone (test plumbing only)."""
    import torch

    from flint.core.heads import TraversabilityMLP
    from flint.io.checkpoint import HeadMetadata, save_head
    from flint.plugins.backbones.efficientnet import EfficientNetLite0

    torch.manual_seed(0)
    mlp = TraversabilityMLP(EfficientNetLite0.feature_dim)
    save_head(path, mlp, HeadMetadata("efficientnet_lite0", EfficientNetLite0.feature_dim, "t"))
    return path


def bag_grids(bag_dir: Path, topic: str = "/flint/costmap") -> list[dict[str, Any]]:
    """The grids of a rosbag2 MCAP, decoded by the mcap library (not FLINT), with the channel's
    recorded QoS."""
    reader_mod = pytest.importorskip("mcap.reader")
    decoder = pytest.importorskip("mcap_ros2.decoder", reason="pip install mcap-ros2-support")
    (mcap_file,) = bag_dir.glob("*.mcap")
    out = []
    with open(mcap_file, "rb") as f:
        reader = reader_mod.make_reader(f, decoder_factories=[decoder.DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages(topics=[topic]):
            o = msg.info.origin.position
            out.append(
                {
                    "stamp": msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                    "log_time": message.log_time,
                    "shape": (msg.info.width, msg.info.height),
                    "origin": [o.x, o.y, o.z],
                    "data": list(msg.data),
                    "qos": channel.metadata.get("offered_qos_profiles", ""),
                }
            )
    return out


def is_unknown(grid: dict[str, Any]) -> bool:
    return set(grid["data"]) == {-1}


@pytest.mark.parametrize("stop", ["log end", "SIGINT", "SIGTERM"])
def test_every_stop_latches_unknown_on_the_wire_and_in_the_bag(
    stop: str, domain: int, tmp_path: Path, make_bag: Callable[..., Any]
) -> None:
    import signal

    bag = make_bag("rosbag2-mcap", n_frames=6 if stop == "log end" else 300, size=(128, 96))
    marker = tmp_path / "first-grid"
    plan = {"domain": domain, "until": -2, "timeout": 120, "marker": str(marker)}
    peer = Peer("subscribe", plan, tmp_path)
    out = tmp_path / "run"
    proc = run_cli(
        [
            "+head=mlp",
            f"head.mlp.checkpoint={cli_head(tmp_path / 'head.safetensors')}",
            f"source.path={bag.path}",
            "backbone.input_size=[96,128]",
            "sink=[dds,mcap]",
            f"sink.dds.domain_id={domain}",
            f"out={out}",
            "progress=false",
        ],
        text=True,
    )
    if stop != "log end":
        assert wait_for(lambda: marker.exists() or proc.poll() is not None, 120.0)
        assert proc.poll() is None, "the run ended before it could be interrupted"
        proc.send_signal(getattr(signal, stop))
    _, err = proc.communicate(timeout=120)
    expected_rc = {"log end": 0, "SIGINT": 130, "SIGTERM": 143}[stop]
    assert proc.returncode == expected_rc, err[-3000:]
    assert "Traceback" not in err, err[-3000:]

    wire = peer.result()["grids"]
    assert wire and is_unknown(wire[-1]), "the subscriber's last grid must be all unknown"
    stamps = [g["stamp"] for g in wire]
    assert stamps == sorted(stamps), "stamps never go back on the topic"

    recorded = bag_grids(out / "costmap_bag")
    from rosbags.rosbag2 import Reader

    with Reader(out / "costmap_bag") as reader:  # a finished bag: metadata.yaml and footer
        assert reader.message_count > len(recorded)
    last, before = recorded[-1], recorded[-2]
    assert is_unknown(last) and not is_unknown(before)
    assert (last["stamp"], last["shape"]) == (
        wire[-1]["stamp"],
        (wire[-1]["width"], wire[-1]["height"]),
    )
    assert last["origin"] == pytest.approx(before["origin"]), "the last fresh grid's geometry"
    assert last["stamp"] == before["stamp"] + 1
    fresh = [g for g in recorded if g["stamp"] in set(bag.stamps_ns)]
    assert all(is_unknown(g) for g in recorded if g not in fresh), "the bag holds what the wire did"
    assert [g["stamp"] for g in recorded] == sorted(g["stamp"] for g in recorded)

    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == len(fresh), "an interrupted run counts exactly what it wrote"
    assert summary["published"]["dds"]["unknown"] == len(recorded) - len(fresh) >= 1
    assert summary["interrupted"] is (stop != "log end")
    assert summary["signal"] == ("" if stop == "log end" else stop)
    if stop == "log end":
        assert summary["frames"] == 6


def test_idle_timeout_of_a_live_source_ends_with_unknown_on_the_wire(
    domain: int, tmp_path: Path
) -> None:
    plan = {**camera_plan(domain, 3, 0.2, costmaps=True), "until": -2}
    peer = Peer("camera", plan, tmp_path)
    sink = DdsSink(DdsSink.Config(domain_id=domain, max_age_s=0.0))
    summary = pipeline(sink).run(dds_source(domain, 1.5))
    grids = peer.result()["costmaps"]
    assert summary.frames == 3
    assert grids and is_unknown(grids[-1]), "idle timeout: the last grid is unknown"
    assert summary.published["dds"] == {"costmap": 3, "overlay": 3, "unknown": 1}


def test_a_slow_machine_neither_flickers_nor_sends_stamps_back(domain: int, tmp_path: Path) -> None:
    replay = frames(6)  # stamps 0.1 s apart, each frame takes 0.35 s: slower than max_age_s
    peer = Peer("subscribe", {"domain": domain, "until": -2, "timeout": 60}, tmp_path)
    sink = DdsSink(DdsSink.Config(domain_id=domain, max_age_s=0.1))
    summary = pipeline(sink, process_delay_s=0.35).run(PacedSource(replay, sink, 0.0))
    assert summary.frames == 6
    grids = peer.result()["grids"]
    stamps = [g["stamp"] for g in grids]
    assert stamps == sorted(stamps), f"stamps went back: {stamps}"
    assert grids and is_unknown(grids[-1])
    unknown = summary.published["dds"]["unknown"]
    assert unknown <= 2, "at most one at start (frame time not known yet) and the closing one"
    assert summary.published["dds"]["costmap"] == 6


def test_summary_table_counts_unknown_publishes(domain: int) -> None:
    sink = DdsSink(DdsSink.Config(domain_id=domain, max_age_s=0.0))
    summary = pipeline(sink).run(ListFrameSource(frames(2)))
    assert summary.published["dds"]["unknown"] == 1
    assert "sink dds published: costmap 2, overlay 2, unknown 1" in summary.table()


# --- replaying a recorded bag the way `ros2 bag play` does -----------------------------------


@contextlib.contextmanager
def played_like_ros2_bag(bag_dir: Path, domain: int) -> Iterator[None]:
    """Republish /flint/costmap from a rosbag2 with the QoS the bag recorded for it, as
    `ros2 bag play` does (the ROS 2 default, volatile, where the bag recorded none); the
    player's writer lives until the block ends."""
    from rosbags.interfaces import QosDurability, QosReliability
    from rosbags.rosbag2 import Reader

    from flint.io.dds import DdsConnection
    from flint.io.ros_topics import COSTMAP_TYPE, QosSpec

    with Reader(bag_dir) as reader:
        (conn,) = [c for c in reader.connections if c.topic == "/flint/costmap"]
        spec = QosSpec(reliable=True, transient_local=False, depth=10)
        for p in conn.ext.offered_qos_profiles[:1]:
            spec = QosSpec(
                reliable=p.reliability == QosReliability.RELIABLE,
                transient_local=p.durability == QosDurability.TRANSIENT_LOCAL,
                depth=p.depth,
            )
        dds = DdsConnection(domain)
        writer = dds.writer("/flint/costmap", COSTMAP_TYPE, spec)
        for _, _, raw in reader.messages(connections=[conn]):
            writer.write(writer.data_type(TS.deserialize_cdr(raw, COSTMAP_TYPE)))
    try:
        yield
    finally:
        del writer, dds


def test_recorded_costmaps_replay_latched_to_a_late_nav2_subscriber(
    domain: int, tmp_path: Path
) -> None:
    from flint.io.rosbag2_sink import Rosbag2Sink

    estimates = pipeline().process(frames(3))
    bag_dir = tmp_path / "costmap_bag"
    with Rosbag2Sink(Rosbag2Sink.Config(path=str(bag_dir))) as sink:
        for est in estimates:
            sink.write(est)
    recorded = bag_grids(bag_dir)
    latched = {"reliability": "reliable", "durability": "transient_local", "depth": 1}
    (offered,) = yaml.safe_load(recorded[0]["qos"])  # what the MCAP channel carries
    assert {k: offered[k] for k in latched} == latched
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    (topic,) = [
        t["topic_metadata"]
        for t in meta["topics_with_message_count"]
        if t["topic_metadata"]["name"] == "/flint/costmap"
    ]
    (profile,) = topic["offered_qos_profiles"]
    assert {k: profile[k] for k in latched} == latched, "and metadata.yaml, as ros2 bag record"
    with played_like_ros2_bag(bag_dir, domain):
        # the player has written everything before Nav2 subscribes
        plan = {"domain": domain, "until": -1, "timeout": 20}
        got = Peer("subscribe", plan, tmp_path).result()["grids"]
    assert len(got) == 1, "a transient-local StaticLayer gets the newest grid on subscribing"
    assert_same_grid(got[0], estimates[-1].costmaps["h"])
