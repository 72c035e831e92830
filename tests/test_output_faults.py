"""Output faults through the real CLI: a clear error line, never a traceback, and nothing left
behind by a run that could not start.

A full disk is a file size limit (RLIMIT_FSIZE) on the ``flint run`` process: every write past
it fails the way one to a full disk does (EFBIG rather than ENOSPC), while the small files a
run finishes with still fit.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from flint.cli import main
from flint.core.heads import TraversabilityMLP
from flint.io.bag_reader import open_bag
from flint.io.checkpoint import HeadMetadata, save_head
from flint.io.outputs import OutputError
from flint.io.rosbag2_writer import BagWriter
from flint.plugins.backbones.efficientnet import EfficientNetLite0


@pytest.fixture
def run_args(tmp_path: Path) -> Callable[..., list[str]]:
    """``flint run`` arguments for a bag, a head and an out folder, plus extra overrides."""
    ckpt = tmp_path / "head.safetensors"
    dim = EfficientNetLite0.feature_dim
    save_head(ckpt, TraversabilityMLP(dim), HeadMetadata("efficientnet_lite0", dim, "test"))

    def args(bag: Any, out: Path | str, *extra: str) -> list[str]:
        path = bag.path if hasattr(bag, "path") else bag
        return [
            "run",
            "+head=mlp",
            f"head.mlp.checkpoint={ckpt}",
            f"source.path={path}",
            "backbone.input_size=[96,128]",
            f"out={out}",
            "progress=false",
            *extra,
        ]

    return args


def one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.startswith("flint: error:"), err
    assert "Traceback" not in err
    return err


def test_out_naming_a_file_is_an_error_before_anything_runs(
    tmp_path: Path,
    make_bag: Callable[..., Any],
    run_args: Callable[..., list[str]],
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "notes.txt"
    out.write_text("mine")
    assert main(run_args(make_bag(n_frames=2), out)) == 2
    err = one_error_line(capsys)
    assert f"out={out} is a file, not a folder" in err
    assert out.read_text() == "mine"


def unwritable_folder(tmp_path: Path) -> Path:
    """A folder this user may not create files in."""
    if os.geteuid() != 0:
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o555)
        return locked
    for candidate in (Path("/proc/sys"),):  # read-only even for root in a container
        if candidate.is_dir() and not os.access(candidate, os.W_OK):
            return candidate
    pytest.skip("running as root with no read-only folder to write into")


def test_out_in_a_folder_the_user_cannot_write_is_an_error(
    tmp_path: Path,
    make_bag: Callable[..., Any],
    run_args: Callable[..., list[str]],
    capsys: pytest.CaptureFixture[str],
) -> None:
    locked = unwritable_folder(tmp_path)
    out = locked / "run"
    assert main(run_args(make_bag(n_frames=2), out)) == 2
    err = one_error_line(capsys)
    assert f"cannot write out={out}" in err and str(locked) in err
    assert not out.exists()


def folder_refusing_new_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A folder whose permission bits say this user may write there while creating a file or
    folder in it fails, as on an NFS share that squashes root: /proc as root; for another user
    a read-only folder with ``os.access`` answering yes."""
    if os.geteuid() == 0:
        if not os.access("/proc", os.W_OK):
            pytest.skip("/proc is not writable by its permission bits here")
        return Path("/proc")
    locked = tmp_path / "squashed"
    locked.mkdir(mode=0o555)
    monkeypatch.setattr(os, "access", lambda *_args, **_kwargs: True)
    return locked


def test_a_folder_refusing_new_files_despite_its_permission_bits_is_an_error(
    tmp_path: Path,
    make_bag: Callable[..., Any],
    run_args: Callable[..., list[str]],
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    refusing = folder_refusing_new_files(tmp_path, monkeypatch)
    out = refusing / "flint-run"
    assert main(run_args(make_bag(n_frames=2), out)) == 2
    err = one_error_line(capsys)
    assert f"cannot write out={out}: a folder cannot be created in {refusing}" in err
    assert not out.exists()
    assert not [p for p in refusing.iterdir() if p.name.startswith(".flint-probe-")]


@pytest.mark.parametrize(
    ("command", "target"),
    [
        (["label", "strategy=[traj]"], "out"),
        (["label", "strategy=[traj]", "out={tmp}/labels"], "cache"),
        (["train", "strategy=traj", "labels={tmp}"], "head.safetensors"),
        (["eval", "zero-shot", "heads=[{tmp}/h.safetensors]", "data={tmp}"], "out"),
        (["eval", "driven-cost", "heads=[{tmp}/h.safetensors]", "data={tmp}"], "out"),
        (["report", "labels={tmp}"], "report.html"),
        (["sim", "record", "duration=1"], "out"),
        (["sim", "preview"], "sheet.png"),
        (["sim", "audit", "logs=[{tmp}/log]"], "audit.json"),
    ],
)
def test_every_command_refuses_an_output_it_cannot_write_before_any_work(
    command: list[str],
    target: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """No log, label or head named here exists: the output is checked first."""
    refusing = folder_refusing_new_files(tmp_path, monkeypatch)
    args = [a.format(tmp=tmp_path) for a in command]
    key = "cache" if target == "cache" else "out"
    where = refusing / ("features" if target == "cache" else target)
    assert main([*args, f"{key}={where}"]) == 2
    err = one_error_line(capsys)
    assert f"cannot write {key}={where}" in err
    assert not where.exists()


def test_a_bag_writer_that_cannot_create_its_folder_raises_an_output_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = folder_refusing_new_files(tmp_path, monkeypatch) / "flint-run" / "costmap_bag"
    with pytest.raises(OutputError, match=f"cannot write {path}"):
        BagWriter(path, "rosbag2-mcap").open()


def forbid_loading_the_backbone(monkeypatch: pytest.MonkeyPatch) -> None:
    """Loading the (default) backbone fails the test: what is checked must fail first."""

    def loaded(*_args: object, **_kwargs: object) -> None:
        raise AssertionError("the backbone was loaded before the bad input was reported")

    monkeypatch.setattr(EfficientNetLite0, "__init__", loaded)


@pytest.mark.parametrize(
    ("fault", "expected"),
    [
        ("no such log", "bag {bad} does not exist"),
        ("no such image topic", "has no image topic '/no_camera'"),
        ("sink path not writable", "cannot write sink.mcap.path="),
        ("png path not writable", "cannot write sink.png.path="),
    ],
)
def test_a_bad_source_or_sink_is_reported_before_the_backbone_loads(
    fault: str,
    expected: str,
    tmp_path: Path,
    make_bag: Callable[..., Any],
    run_args: Callable[..., list[str]],
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A first run compiles its backbone for seconds to a minute: a mistyped log, topic or
    output path must not wait for that."""
    bag = make_bag(n_frames=2)
    bad, extra = bag.path, []
    if fault == "no such log":
        bad = tmp_path / "missing_bag"
    elif fault == "no such image topic":
        extra = ["source.image_topic=/no_camera"]
    else:
        refusing = folder_refusing_new_files(tmp_path, monkeypatch)
        if fault == "sink path not writable":
            extra = [f"sink.mcap.path={refusing / 'bag'}"]
        else:
            extra = ["sink=[mcap,png]", f"sink.png.path={refusing / 'pictures'}"]
    forbid_loading_the_backbone(monkeypatch)
    assert main(run_args(bad, tmp_path / "run", *extra)) == 2
    assert expected.format(bad=bad) in one_error_line(capsys)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("option", "expected"),
    [
        ("threads=-1", "threads must be 0 (auto"),
        ("prefetch=-2", "prefetch=-2"),
        ("max_frames=-1", "max_frames=-1"),
        ("batch_size=0", "batch_size=0"),
    ],
)
def test_a_negative_count_is_an_error_before_anything_loads(
    option: str,
    expected: str,
    tmp_path: Path,
    make_bag: Callable[..., Any],
    run_args: Callable[..., list[str]],
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    forbid_loading_the_backbone(monkeypatch)
    assert main(run_args(make_bag(n_frames=2), tmp_path / "run", option)) == 2
    assert expected in one_error_line(capsys)


@pytest.mark.parametrize(
    ("fault", "expected"),
    [
        ("no such log", "does not exist"),
        ("not a bag", "is not a ROS bag"),
        ("no odometry topic", "/no_odom"),
    ],
)
def test_an_input_failure_creates_nothing_so_the_rerun_works(
    fault: str,
    expected: str,
    tmp_path: Path,
    make_bag: Callable[..., Any],
    run_args: Callable[..., list[str]],
    capsys: pytest.CaptureFixture[str],
) -> None:
    bag = make_bag(n_frames=2)
    out = tmp_path / "run"
    bad, extra = bag.path, []
    if fault == "no such log":
        bad = tmp_path / "missing_bag"
    elif fault == "not a bag":
        bad = tmp_path / "notes.txt"
        bad.write_text("not a bag")
    else:
        extra = ["source.odom_topic=/no_odom"]
    assert main(run_args(bad, out, *extra)) == 2
    assert expected in one_error_line(capsys)
    assert not out.exists(), "a run that cannot start leaves no empty out/costmap_bag"
    assert main(run_args(bag, out)) == 0, capsys.readouterr().err
    assert (out / "costmap_bag" / "metadata.yaml").exists()


def test_an_existing_bag_names_the_key_that_replaces_it(
    tmp_path: Path,
    make_bag: Callable[..., Any],
    run_args: Callable[..., list[str]],
    capsys: pytest.CaptureFixture[str],
) -> None:
    bag, out = make_bag(n_frames=2), tmp_path / "run"
    assert main(run_args(bag, out)) == 0
    capsys.readouterr()
    assert main(run_args(bag, out)) == 2
    err = one_error_line(capsys)
    assert "sink.mcap.overwrite=true" in err and "(sink.overwrite" not in err
    assert main(run_args(bag, out, "sink.mcap.overwrite=true")) == 0, "the key it names works"


def _limit_file_size(limit: int) -> Callable[[], None]:
    def limit_child() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return limit_child


def test_a_full_disk_is_an_error_line_keeping_summary_metadata_and_the_chunks_written(
    tmp_path: Path, make_bag: Callable[..., Any], run_args: Callable[..., list[str]]
) -> None:
    bag, out = make_bag(n_frames=30, size=(128, 96)), tmp_path / "run"
    res = subprocess.run(
        [sys.executable, "-m", "flint.cli", *run_args(bag, out)],
        capture_output=True,
        text=True,
        timeout=600,
        preexec_fn=_limit_file_size(600_000),  # a bag chunk is 256 KiB: the third does not fit
    )
    assert res.returncode == 2, res.stderr[-3000:]
    assert "Traceback" not in res.stderr, res.stderr[-3000:]
    errors = [line for line in res.stderr.splitlines() if line.startswith("flint: error:")]
    assert len(errors) == 1 and "cannot write" in errors[0] and "full" in errors[0], res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["error"] and 0 < summary["frames"] < 30
    bag_dir = out / "costmap_bag"
    assert (bag_dir / "metadata.yaml").exists(), "metadata.yaml still fits on the disk"
    with open_bag(bag_dir) as log:
        grids = list(log.messages(["/flint/costmap"]))
    assert 0 < len(grids) <= summary["frames"], "the complete chunks are readable"
