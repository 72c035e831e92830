"""End to end: a rosbag2 MCAP written with rosbags → `flint run` (subprocess) → /flint/costmap
read back with the mcap library's own ROS 2 decoder, cell for cell."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from flint.core.heads import TraversabilityMLP
from flint.core.ipm import GridSpec, GroundProjector
from flint.io.checkpoint import HeadMetadata, save_head
from flint.plugins.backbones.efficientnet import EfficientNetLite0

INPUT_SIZE = [96, 128]


def write_head(path: Path, seed: int = 0) -> TraversabilityMLP:
    """An untrained head for efficientnet_lite0 (test plumbing only: never shipped)."""
    torch.manual_seed(seed)
    mlp = TraversabilityMLP(EfficientNetLite0.feature_dim)
    save_head(path, mlp, HeadMetadata("efficientnet_lite0", EfficientNetLite0.feature_dim, "test"))
    return mlp


def read_topic(bag_dir: Path, topic: str) -> list[Any]:
    """Decode every message of ``topic`` with mcap + mcap-ros2-support (not FLINT's reader)."""
    reader_mod = pytest.importorskip("mcap.reader")
    decoder = pytest.importorskip(
        "mcap_ros2.decoder", reason="independent reader: pip install mcap-ros2-support"
    )
    (mcap_file,) = bag_dir.glob("*.mcap")
    with open(mcap_file, "rb") as f:
        reader = reader_mod.make_reader(f, decoder_factories=[decoder.DecoderFactory()])
        return [msg for _, _, _, msg in reader.iter_decoded_messages(topics=[topic])]


def expected_costmaps(bag: Any, mlp: TraversabilityMLP) -> list[np.ndarray]:
    """The head's probabilities on the bag's true images, pushed through the IPM in-process."""
    backbone = EfficientNetLite0(EfficientNetLite0.Config(input_size=INPUT_SIZE))
    proj = GroundProjector(GridSpec(), bag.camera, bag.T_base_camera, backbone.grid_shape)
    out = []
    for stamp, image in zip(bag.stamps_ns, bag.images, strict=True):
        with torch.no_grad():
            p = torch.sigmoid(mlp(backbone.extract([image]).features))[0].numpy()
        out.append(proj.project(p, stamp, bag.true_pose(stamp)))
    return out


def test_flint_run_writes_the_heads_costmap(tmp_path: Path, make_bag: Callable[..., Any]) -> None:
    bag = make_bag("rosbag2-mcap", n_frames=4, size=(128, 96))
    ckpt = tmp_path / "head.safetensors"
    mlp = write_head(ckpt)
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "flint.cli", "run", "+head=mlp", f"head.mlp.checkpoint={ckpt}"]
    cmd += [f"source.path={bag.path}", f"backbone.input_size=[{INPUT_SIZE[0]},{INPUT_SIZE[1]}]"]
    # exact cells: the backbone and heads in fp32, as the reference (bf16 moves a cell by up to
    # a few cost units: docs/speed.md)
    cmd += [f"out={out}", "progress=false", "head_precision=fp32", "backbone.runtime=eager"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert res.returncode == 0, res.stderr
    assert "4 frames" in res.stdout and "backbone" in res.stdout

    grids = read_topic(out / "costmap_bag", "/flint/costmap")
    expected = expected_costmaps(bag, mlp)
    assert len(grids) == len(expected) == 4
    for msg, exp in zip(grids, expected, strict=True):
        data = np.asarray(msg.data, dtype=np.int8).reshape(msg.info.height, msg.info.width)
        assert msg.header.frame_id == "odom"
        assert msg.info.resolution == pytest.approx(0.1)
        assert (msg.info.origin.position.x, msg.info.origin.position.y) == pytest.approx(
            exp.origin_xyz[:2]
        )
        assert data.shape == exp.data.shape
        np.testing.assert_array_equal(data == -1, exp.data == -1)
        assert np.abs(data.astype(int) - exp.data).max() <= 1  # thread-count float noise at .5
        assert (data == exp.data).mean() > 0.99
        assert (data >= 0).sum() > 100  # the camera sees a real part of the grid

    overlays = read_topic(out / "costmap_bag", "/flint/traversability")
    assert len(overlays) == 4 and overlays[0].encoding == "rgb8"
    assert read_topic(out / "costmap_bag", "/tf") and read_topic(out / "costmap_bag", "/tf_static")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 4 and "backbone" in summary["stages_ms"]


def test_a_camera_that_sees_no_grid_cell_is_warned_about(
    tmp_path: Path, make_bag: Callable[..., Any]
) -> None:
    """Costmaps that can only be unknown (here: max_range shorter than the nearest ground the
    camera sees) say so once, instead of silently publishing nothing known."""
    bag = make_bag("rosbag2-mcap", n_frames=2, size=(32, 24))
    ckpt = tmp_path / "head.safetensors"
    write_head(ckpt)
    cmd = [sys.executable, "-m", "flint.cli", "run", "+head=mlp", f"head.mlp.checkpoint={ckpt}"]
    cmd += [f"source.path={bag.path}", f"out={tmp_path / 'run'}", "progress=false"]
    cmd += ["backbone.input_size=[96,128]", "costmap.max_range=0.1"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    warnings = [line for line in res.stderr.splitlines() if "sees none of the costmap" in line]
    assert len(warnings) == 1, res.stderr
    assert "32x24 camera" in warnings[0] and "max_range 0.1 m" in warnings[0]


def test_every_odom_costmap_of_a_turning_run_has_the_same_size(
    tmp_path: Path, make_bag: Callable[..., Any]
) -> None:
    bag = make_bag("rosbag2-mcap", n_frames=30, size=(64, 48))  # turns 1.5 rad in 3 s
    ckpt = tmp_path / "head.safetensors"
    write_head(ckpt)
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "flint.cli", "run", "+head=mlp", f"head.mlp.checkpoint={ckpt}"]
    cmd += [f"source.path={bag.path}", f"out={out}", "progress=false"]
    cmd += ["backbone.input_size=[96,128]", "sink.mcap.overlay_every=0"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    grids = read_topic(out / "costmap_bag", "/flint/costmap")
    assert len(grids) == 30
    side = GridSpec().odom_cells
    assert {(g.info.width, g.info.height) for g in grids} == {(side, side)}


def test_a_second_run_starts_from_the_compiled_model_cache_sooner(
    tmp_path: Path, make_bag: Callable[..., Any]
) -> None:
    """Start-up (issue 16): the first run compiles the backbone and caches it; the second
    reads it back, says so, and hands its first frame to the sinks sooner after launch. (The
    3 s figure of docs/speed.md is measured, not asserted: it depends on the machine.)"""
    pytest.importorskip("openvino")
    bag = make_bag("rosbag2-mcap", n_frames=2, size=(128, 96))
    ckpt = tmp_path / "head.safetensors"
    write_head(ckpt)
    env = {**os.environ, "FLINT_CACHE_DIR": str(tmp_path / "cache")}
    summaries = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        cmd = [sys.executable, "-m", "flint.cli", "run", "+head=mlp"]
        cmd += [f"head.mlp.checkpoint={ckpt}", f"source.path={bag.path}", "max_frames=1"]
        cmd += ["backbone.runtime=openvino", f"out={out}", "progress=false"]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
        assert res.returncode == 0, res.stderr
        assert "s after launch" in res.stdout
        summaries.append(json.loads((out / "summary.json").read_text()))
    first, second = summaries
    print(
        f"first frame after launch: {first['first_frame_s']:.2f} s compiling, "
        f"{second['first_frame_s']:.2f} s from the cache"
    )
    assert "compiled, cached for the next run" in first["backbone_runtime"]
    assert second["backbone_runtime"] == "openvino (from the compiled-model cache)"
    assert 0 < second["first_frame_s"] < first["first_frame_s"]
