"""TartanDrive 2.0 readers on fixtures written in the dataset's own formats.

The folder fixture is written the way ``striest/rosbag_to_dataset`` writes a run (``cv2.imwrite`` of
the bgr8 message bytes, ``np.savetxt`` of float seconds, ``np.save`` of (N, 13) odometry rows); the
bag fixture is a ROS 1 bag with the recording's topic names, frame names and calibration, read
through BagSource with the ``conf/source/tartandrive.yaml`` preset.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from omegaconf import OmegaConf

from flint.assemble import build_plugin
from flint.config import compose_config
from flint.core.errors import ConfigError, SourceError
from flint.core.registry import Registry, build_config
from flint.core.types import CameraModel
from flint.io import ros_convert as rc
from flint.io.bag_source import BagSource
from flint.io.rosbag2_writer import BagWriter
from flint.io.tartandrive import TartanDriveFolderSource

PRESET = Path(__file__).resolve().parents[1] / "conf" / "source" / "tartandrive.yaml"
T0_S = 1_699_990_000.0
SIZE = (64, 34)  # the MultiSense's 1024x544, scaled by 1/16
SCALE = SIZE[0] / 1024
N_FRAMES = 6
SPEED, YAW_RATE = (2.0, 0.5, 0.0), 0.3
# Published calibration (sources in flint/io/tartandrive.py): rectified P, raw K and D, and the
# vehicle-to-camera extrinsics (maps vehicle points into the left optical frame).
P_LEFT = (477.6049499511719, 499.5, 252.0)
K_RAW = (455.77496337890625, 497.1180114746094, 456.319091796875, 251.58502197265625)
D_RAW = [-0.03597196191549301, 0.08101943135261536, -0.00028405245393514633, 0.0011874435003846884]
CAM_FROM_VEHICLE = ([0.17265, -0.15227, 0.05708], [0.55940, -0.54718, 0.44603, 0.43442])
# The MultiSense head mount published on tf: vehicle -> multisense/head -> left optical frame.
HEAD_MOUNT = ([-0.09492452, 0.06414485, -0.135983], [-0.01191501, 0.11306512, 0.000305, 0.99351609])
OPTICAL_MOUNT = ([0.005, 0.105, 0.0], [-0.5, 0.5, -0.5, 0.5])
LEFT_FRAME = "multisense/left_camera_optical_frame"


def transform(t: Any, q: Any) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rc.quaternion_to_matrix(np.asarray(q, dtype=float))
    T[:3, 3] = t
    return T


def true_pose(t_s: float) -> np.ndarray:
    """T_odom_vehicle: constant velocity and yaw rate from T0_S."""
    s = t_s - T0_S
    half_yaw = YAW_RATE * s / 2
    return transform([v * s for v in SPEED], [0, 0, np.sin(half_yaw), np.cos(half_yaw)])


def pattern(i: int, channels: int = 3) -> np.ndarray:
    """An RGB (or mono) image that differs per frame and has distinct red and blue."""
    w, h = SIZE
    x = np.linspace(0, 255, w, dtype=np.float32)[None, :].repeat(h, 0)
    rgb = np.stack([x, np.full_like(x, 40 * i % 256), 255 - x], axis=-1).astype(np.uint8)
    return rgb if channels == 3 else rgb[..., :1]


def image_stamps() -> np.ndarray:
    return T0_S + 0.1 * np.arange(N_FRAMES) + 0.0123


def ns(t_s: float) -> int:
    return round(t_s * 1e9)


# --- the per-modality release --------------------------------------------------------------


def write_modality(folder: Path, images: list[np.ndarray], stamps: np.ndarray) -> None:
    """Like the converter: ``cv2.imwrite`` of the message bytes (bgr8), then timestamps.txt."""
    folder.mkdir(parents=True)
    for i, img in enumerate(images):
        cv2.imwrite(str(folder / f"{i:06d}.png"), img[..., ::-1] if img.shape[2] == 3 else img)
    np.savetxt(folder / "timestamps.txt", stamps)


def write_odometry(folder: Path, columns: int = 13) -> np.ndarray:
    """``odometry.npy`` at 100 Hz: x y z qx qy qz qw (+ vx vy vz wx wy wz), and its stamps."""
    folder.mkdir(parents=True)
    stamps = T0_S - 0.05 + 0.01 * np.arange(round(N_FRAMES * 10 + 10))
    rows = []
    for t in stamps:
        T = true_pose(t)
        twist = [*SPEED, 0.0, 0.0, YAW_RATE]
        rows.append([*T[:3, 3], *rc.matrix_to_quaternion(T[:3, :3]), *twist][:columns])
    np.save(folder / "odometry.npy", np.asarray(rows))
    np.savetxt(folder / "timestamps.txt", stamps)
    return stamps


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    """One run in the release layout: image_left_color, image_right, super_odom, gps_odom."""
    run = tmp_path / "kitti" / "all_topics" / "2023-11-14-14-45-20_gupta"
    stamps = image_stamps()
    write_modality(run / "image_left_color", [pattern(i) for i in range(N_FRAMES)], stamps)
    write_modality(run / "image_right", [pattern(i, 1) for i in range(N_FRAMES)], stamps)
    write_odometry(run / "super_odom")
    write_odometry(run / "gps_odom", columns=7)
    (run / "data_extraction.log").write_text("done\n")
    return run


def folder_source(root: Path, **options: Any) -> TartanDriveFolderSource:
    return TartanDriveFolderSource(TartanDriveFolderSource.Config(root=str(root), **options))


def vehicle_height(camera_height: float = 1.8) -> float:
    T_vehicle_camera = np.linalg.inv(transform(*CAM_FROM_VEHICLE))
    return camera_height - T_vehicle_camera[2, 3]


def test_reads_a_run_in_the_release_layout(run_dir: Path) -> None:
    source = folder_source(run_dir)
    frames = list(source.frames())
    assert source.stats.delivered == N_FRAMES and not source.stats.skipped
    lift = np.eye(4)
    lift[2, 3] = -vehicle_height()
    for i, (frame, t) in enumerate(zip(frames, image_stamps(), strict=True)):
        assert abs(frame.stamp_ns - ns(t)) < 1_000 and frame.seq == i
        np.testing.assert_array_equal(frame.image, pattern(i))  # PNG is lossless, bgr8 → RGB
        assert frame.frame_id == LEFT_FRAME
        np.testing.assert_allclose(frame.T_odom_base, true_pose(t) @ lift, atol=1e-6)
    cam = frames[0].camera
    assert (cam.width, cam.height) == SIZE
    np.testing.assert_allclose(cam.K[0, 0], P_LEFT[0] * SCALE)
    np.testing.assert_allclose(cam.K[:2, 2], np.array(P_LEFT[1:]) * SCALE)


def test_camera_mount_is_the_published_extrinsics_above_the_ground(run_dir: Path) -> None:
    (frame,) = list(folder_source(run_dir, max_frames=1).frames())
    T_vehicle_camera = np.linalg.inv(transform(*CAM_FROM_VEHICLE))
    lift = np.eye(4)
    lift[2, 3] = vehicle_height()
    np.testing.assert_allclose(frame.T_base_camera, lift @ T_vehicle_camera, atol=1e-4)
    assert frame.T_base_camera[2, 3] == pytest.approx(1.8)
    forward = frame.T_base_camera[:3, 2]  # optical z: ahead and about 13 degrees down
    assert forward[0] > 0.95 and np.degrees(np.arcsin(-forward[2])) == pytest.approx(13, abs=0.5)
    T_head_chain = transform(*HEAD_MOUNT) @ transform(*OPTICAL_MOUNT)
    np.testing.assert_allclose(T_vehicle_camera, T_head_chain, atol=2e-4)  # two sources agree


def test_right_camera_sits_one_baseline_to_the_right(run_dir: Path) -> None:
    (left,) = list(folder_source(run_dir, max_frames=1).frames())
    (right,) = list(folder_source(run_dir, camera="image_right", max_frames=1).frames())
    assert right.frame_id == "multisense/right_camera_optical_frame"
    assert np.all(right.image == right.image[..., :1])  # mono PNG read as grey RGB
    T_left_right = np.linalg.inv(left.T_base_camera) @ right.T_base_camera
    np.testing.assert_allclose(T_left_right[:3, 3], [100.14994812 / 477.60494995, 0, 0], atol=1e-6)


def test_seven_column_odometry_and_frames_without_pose(run_dir: Path) -> None:
    gps = list(folder_source(run_dir, odometry="gps_odom").frames())
    assert len(gps) == N_FRAMES and all(f.T_odom_base is not None for f in gps)
    bare = list(folder_source(run_dir, odometry="").frames())
    assert len(bare) == N_FRAMES and all(f.T_odom_base is None for f in bare)


def test_swap_red_blue_for_rgb8_recordings(run_dir: Path) -> None:
    (frame,) = list(folder_source(run_dir, swap_red_blue=True, max_frames=1).frames())
    np.testing.assert_array_equal(frame.image, pattern(0)[..., ::-1])


def test_bad_frames_are_skipped_and_counted(run_dir: Path) -> None:
    stamps = image_stamps()
    stamps[2] = stamps[1]  # the converter fills a dropped message with a copy of the last one
    stamps[4] = stamps[1] - 0.05
    np.savetxt(run_dir / "image_left_color" / "timestamps.txt", stamps)
    (run_dir / "image_left_color" / "000003.png").write_bytes(b"not a png")
    odom = np.load(run_dir / "super_odom" / "odometry.npy")
    odom[:, 0] = np.where(np.arange(len(odom)) == 56, np.nan, odom[:, 0])  # just before frame 5
    np.save(run_dir / "super_odom" / "odometry.npy", odom)
    source = folder_source(run_dir)
    frames = list(source.frames())
    assert [f.seq for f in frames] == [0, 1]
    assert dict(source.stats.skipped) == {
        "repeated frame": 1,
        "undecodable image": 1,
        "timestamp went backwards": 1,
        "non-finite pose": 1,
    }


def test_image_far_from_any_odometry_is_skipped(run_dir: Path) -> None:
    stamps = image_stamps()
    stamps[-1] += 10.0
    np.savetxt(run_dir / "image_left_color" / "timestamps.txt", stamps)
    source = folder_source(run_dir)
    assert len(list(source.frames())) == N_FRAMES - 1
    assert source.stats.skipped == {"no pose within tolerance": 1}


def test_max_frames(run_dir: Path) -> None:
    source = folder_source(run_dir, max_frames=2)
    assert len(list(source.frames())) == 2 == source.stats.delivered


def _drop_png(run: Path) -> None:
    (run / "image_left_color" / "000004.png").unlink()


def _tar_only(run: Path) -> None:
    (run / "image_left_color").rename(run / "elsewhere")
    (run / "image_left_color.tar").write_bytes(b"")


def _short_odometry(run: Path) -> None:
    np.savetxt(run / "super_odom" / "timestamps.txt", np.arange(3.0))


def _flat_odometry(run: Path) -> None:
    np.save(run / "super_odom" / "odometry.npy", np.zeros(13))


def _no_odometry(run: Path) -> None:
    (run / "super_odom" / "odometry.npy").unlink()


def _bad_stamp(run: Path) -> None:
    path = run / "image_left_color" / "timestamps.txt"
    path.write_text(path.read_text().replace("\n", "\nnan-ish\n", 1))


def _no_stamps(run: Path) -> None:
    (run / "image_left_color" / "timestamps.txt").unlink()


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (_drop_png, r"has 5 PNGs but timestamps\.txt lists 6 stamps \(missing \['000004\.png'\]"),
        (_tar_only, r"no image_left_color/ folder; unpack it first: tar -xf .*image_right"),
        (_short_odometry, r"odometry\.npy has 70 rows but .* lists 3 stamps"),
        (_flat_odometry, r"\(N, 13\) or \(N, 7\) array of x y z qx qy qz qw vx"),
        (_no_odometry, r"no super_odom/odometry\.npy; odometry folders there: gps_odom"),
        (_bad_stamp, r"timestamps\.txt:2: expected seconds as a number, got 'nan-ish'"),
        (_no_stamps, r"has no timestamps\.txt; files there: 000000\.png"),
    ],
    ids=lambda v: getattr(v, "__name__", ""),
)
def test_unusable_runs_raise_source_errors(
    run_dir: Path, damage: Callable[[Path], None], message: str
) -> None:
    damage(run_dir)
    with pytest.raises(SourceError, match=message):
        list(folder_source(run_dir).frames())


def test_missing_run_folder(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="does not exist"):
        list(folder_source(tmp_path / "nope").frames())


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"camera": "image_left_colour"}, "choose one of image_left_color, image_left"),
        ({"intrinsics": [1.0, 2.0]}, r"\[fx, fy, cx, cy\]"),
        ({"extrinsics": [0, 0, 0, 0, 0, 0, 0]}, "not a valid pose"),
        ({"camera_height_m": 0.0}, "camera_height_m must be positive"),
    ],
)
def test_bad_options_are_config_errors(
    tmp_path: Path, options: dict[str, Any], message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        folder_source(tmp_path, **options)


def test_options_build_from_hydra_style_values(run_dir: Path) -> None:
    cfg = build_config(
        TartanDriveFolderSource,
        OmegaConf.create({"name": "tartandrive", "root": str(run_dir), "image_size": [1024, 544]}),
        "source",
    )
    assert cfg.intrinsics == list(P_LEFT[:1] * 2 + P_LEFT[1:]) and cfg.camera == "image_left_color"
    assert len(list(TartanDriveFolderSource(cfg).frames())) == N_FRAMES


# --- the ROS 1 bags -------------------------------------------------------------------------


def camera_info(stamp: int, ts: Any) -> Any:
    """The rectified camera's CameraInfo as the MultiSense publishes it: raw K and D, rectified P."""
    fx, cx, fy, cy = (v * SCALE for v in K_RAW)
    raw = CameraModel(np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]]), *SIZE, np.array([*D_RAW, 0]))
    info = rc.camera_model_to_camera_info(raw, stamp, LEFT_FRAME, ts)
    f, px, py = (v * SCALE for v in P_LEFT)
    info.P = np.array([f, 0, px, 0, 0, f, py, 0, 0, 0, 1, 0], dtype=np.float64)
    return info


def write_bag(path: Path, compressed: bool) -> str:
    """A TartanDrive-style ROS 1 bag; returns the image topic."""
    topic = "/multisense/left/image_rect_color" + ("/compressed" if compressed else "")
    with BagWriter(path, fmt="ros1") as writer:
        ts = writer.typestore
        head = transform(*HEAD_MOUNT)
        optical = transform(*OPTICAL_MOUNT)
        mount = [
            rc.Transform("vehicle", "multisense/head", head),
            rc.Transform("multisense/head", LEFT_FRAME, optical),
        ]
        writer.write_tf(mount, ns(T0_S - 1), static=True)
        msgs = []
        for t in T0_S - 0.05 + 0.01 * np.arange(N_FRAMES * 10 + 10):
            odom = rc.matrix_to_odometry(true_pose(t), ns(t), "sensor_init", "vehicle", ts)
            msgs.append((ns(t), "/integrated_to_init", odom))
        for i, t in enumerate(image_stamps()):
            stamp = ns(t)
            if compressed:
                image = rc.rgb_to_compressed_msg(pattern(i), stamp, LEFT_FRAME, ts, "png")
            else:
                image = rc.rgb_to_image_msg(pattern(i)[..., ::-1], stamp, LEFT_FRAME, ts)
                image.encoding = "bgr8"
            msgs.append((stamp, topic, image))
            msgs.append(
                (stamp, "/multisense/left/image_rect_color/camera_info", camera_info(stamp, ts))
            )
        for stamp, name, msg in sorted(msgs, key=lambda m: m[0]):
            writer.write(name, msg, stamp)
    return topic


def preset_source(bag: Path, **overrides: Any) -> BagSource:
    """BagSource built from the preset as ``flint run source=tartandrive`` composes it."""
    extra = [f"source.{k}={v}" for k, v in overrides.items()]
    reg = Registry.load()
    cfg = compose_config(reg, "run", ["source=tartandrive", f"source.path={bag}", *extra])
    assert cfg.source.name == "bag"
    source: BagSource = build_plugin(reg, "source", cfg.source)
    return source


@pytest.mark.parametrize("compressed", [False, True], ids=["image-bgr8", "compressed-png"])
def test_preset_reads_a_tartandrive_ros1_bag(tmp_path: Path, compressed: bool) -> None:
    bag = tmp_path / "gupta_0.bag"
    topic = write_bag(bag, compressed)
    overrides = {"image_topic": topic} if compressed else {}
    source = preset_source(bag, **overrides)
    frames = list(source.frames())
    assert source.stats.delivered == N_FRAMES and not source.stats.skipped
    T_vehicle_camera = transform(*HEAD_MOUNT) @ transform(*OPTICAL_MOUNT)
    # the preset lowers base_link from the vehicle origin to the ground below it
    T_ground_vehicle = np.eye(4)
    T_ground_vehicle[2, 3] = source.config.ground_offset_m
    for i, (frame, t) in enumerate(zip(frames, image_stamps(), strict=True)):
        assert frame.stamp_ns == ns(t) and frame.frame_id == LEFT_FRAME
        np.testing.assert_array_equal(frame.image, pattern(i))
        np.testing.assert_allclose(
            frame.T_base_camera, T_ground_vehicle @ T_vehicle_camera, atol=1e-9
        )
        expected_pose = true_pose(t) @ np.linalg.inv(T_ground_vehicle)
        np.testing.assert_allclose(frame.T_odom_base, expected_pose, atol=1e-6)
        assert frame.T_base_camera[2, 3] == pytest.approx(
            1.8, abs=0.01
        )  # camera height above ground
    assert (frames[0].camera.width, frames[0].camera.height) == SIZE


def test_preset_uses_the_rectified_projection(tmp_path: Path) -> None:
    bag = tmp_path / "gupta_0.bag"
    write_bag(bag, compressed=False)
    frame = next(iter(preset_source(bag).frames()))
    assert frame.camera.K[0, 0] == pytest.approx(P_LEFT[0] * SCALE)
    assert not np.any(frame.camera.distortion)


def test_preset_is_a_source_option_of_flint_run() -> None:
    cfg = compose_config(Registry.load(), "run", ["source=tartandrive", "source.path=run_0.bag"])
    assert cfg.source.name == "bag" and cfg.source.odom_topic == "/integrated_to_init"
    assert cfg.source.image_topic == "/multisense/left/image_rect_color"
