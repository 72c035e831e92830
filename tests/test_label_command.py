"""flint label on synthetic logs: shards, resume, the refusals of bad input.

A small backbone input (64 x 64: a 4 x 4 patch grid) keeps the real EfficientNet fast; the
synthetic robot drives at 1 m/s with a 0.5 rad/s yaw rate (tests/conftest.py).
"""

from __future__ import annotations

import json
import shutil
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from flint import cli, hookimpl
from flint.core.interfaces import LabelSample, LabelStrategy
from flint.core.registry import Registry
from flint.core.types import PatchLabels
from flint.label.store import read_tensors

pytest.importorskip("flint_traj", reason="flint-traj is installed by make setup")

SMALL = ["backbone.input_size=[64,64]", "progress=false", "log_level=WARNING"]


def _label(bag: Any, out: Path, *extra: str) -> int:
    opts = bag.source_options()
    args = [f"source.{k}={v}" for k, v in opts.items() if k != "path"]
    return cli.main(["label", f"data=[{bag.path}]", f"out={out}", *SMALL, *args, *extra])


def _summary(out: Path) -> dict[str, Any]:
    return json.loads((out / "summary.json").read_text())


def test_traj_labels_every_frame_that_has_a_horizon(make_bag, tmp_path) -> None:
    bag = make_bag(n_frames=40)  # 4 s at 10 Hz
    assert _label(bag, tmp_path / "out", "strategy=[traj]", "strategy.traj.margin_patches=1") == 0
    entry = _summary(tmp_path / "out")["strategies"]["traj"]
    assert entry["frames"] + entry["frames_dropped"]["log ends before the horizon"] == 40
    assert entry["frames"] >= 15 and entry["positive"] > 0 and entry["negative"] > 0
    tensors, meta = read_tensors(
        tmp_path / "out" / "labels" / "traj" / f"{bag.path.name}.safetensors"
    )
    assert tensors["labels"].shape == (entry["frames"], 4, 4)
    assert meta["strategy"] == "traj"


def test_a_rerun_redoes_nothing_and_changes_no_byte(make_bag, tmp_path) -> None:
    bag = make_bag(n_frames=30)
    out = tmp_path / "out"
    assert _label(bag, out, "strategy=[traj]") == 0
    shard = out / "labels" / "traj" / f"{bag.path.name}.safetensors"
    first, mtime = shard.read_bytes(), shard.stat().st_mtime_ns
    assert _label(bag, out, "strategy=[traj]") == 0
    assert shard.read_bytes() == first and shard.stat().st_mtime_ns == mtime
    # a changed option makes new labels (the fingerprint covers the strategy's config)
    assert _label(bag, out, "strategy=[traj]", "strategy.traj.negatives=2") == 0
    assert shard.stat().st_mtime_ns != mtime


def test_a_log_without_odometry_fails_its_run_with_the_reason(make_bag, tmp_path, capsys) -> None:
    bag = make_bag(n_frames=10, odom=False)
    rc = cli.main(
        ["label", f"data=[{bag.path}]", f"out={tmp_path / 'o'}", "strategy=[traj]", *SMALL]
    )
    assert rc == 1
    summary = _summary(tmp_path / "o")
    assert "Odometry topic '/odom'" in summary["failed"][bag.path.name]
    assert "FAILED" in capsys.readouterr().out


def test_a_log_shorter_than_the_horizon_is_refused(make_bag, tmp_path) -> None:
    bag = make_bag(n_frames=12)  # 1.2 s of driving, a 2 s horizon
    assert _label(bag, tmp_path / "o", "strategy=[traj]") == 1
    msg = _summary(tmp_path / "o")["failed"][bag.path.name]
    assert "shorter than the 2.0 s horizon of traj" in msg


def test_a_cache_of_another_backbone_is_refused(make_bag, tmp_path, capsys) -> None:
    bag = make_bag(n_frames=25)
    cache = tmp_path / "cache"
    assert _label(bag, tmp_path / "a", "strategy=[traj]", f"cache={cache}") == 0
    rc = _label(
        bag, tmp_path / "b", "strategy=[traj]", f"cache={cache}", "backbone.input_size=[96,96]"
    )
    assert rc == 2
    assert "holds features of efficientnet_lite0 (472-d, input [64, 64])" in capsys.readouterr().err


@dataclass
class _NoOptions:
    pass


class WrongShape(LabelStrategy):
    name = "wrong_shape"
    Config = _NoOptions

    def label(self, sample: LabelSample) -> PatchLabels:
        h, w = sample.grid_shape
        return PatchLabels(np.zeros((h + 1, w), np.int8), self.name)


class _Plugin:
    @hookimpl
    def register_label_strategies(self, register: Callable[[type], None]) -> None:
        register(WrongShape)


def test_a_strategy_returning_the_wrong_shape_is_named_and_nothing_written_is_lost(
    make_bag, tmp_path, monkeypatch
) -> None:
    bag = make_bag(n_frames=25)
    out = tmp_path / "out"
    assert _label(bag, out, "strategy=[traj]") == 0
    traj_shard = (out / "labels" / "traj" / f"{bag.path.name}.safetensors").read_bytes()
    load = Registry.load
    monkeypatch.setattr(Registry, "load", lambda: load(extra=[("wrong", _Plugin())]))
    assert _label(bag, out, "strategy=[traj,wrong_shape]") == 1
    msg = _summary(out)["failed"][bag.path.name]
    assert "'wrong_shape' returned labels of shape (5, 4) for a (4, 4) patch grid" in msg
    assert (out / "labels" / "traj" / f"{bag.path.name}.safetensors").read_bytes() == traj_shard
    assert not (out / "labels" / "wrong_shape").exists()


def test_no_strategy_lists_the_options(make_bag, tmp_path, capsys) -> None:
    bag = make_bag(n_frames=5)
    assert _label(bag, tmp_path / "o", "strategy=[]") == 2
    assert "no label strategy" in capsys.readouterr().err


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__]))


# --- flint train / eval refuse bad input before any work ----------------------------------


def test_train_refuses_an_empty_validation_split(make_bag, tmp_path, capsys) -> None:
    bag = make_bag(n_frames=25)
    assert _label(bag, tmp_path / "labels", "strategy=[traj]") == 0  # one run: no val side
    rc = cli.main(["train", "strategy=traj", f"labels={tmp_path / 'labels'}", *SMALL[1:]])
    assert rc == 2
    assert "the val split" in capsys.readouterr().err


def test_train_refuses_labels_whose_features_another_backbone_replaced(
    make_bag, tmp_path, capsys
) -> None:
    bag = make_bag(n_frames=25)
    cache = tmp_path / "cache"
    assert _label(bag, tmp_path / "a", "strategy=[traj]", f"cache={cache}") == 0
    shutil.rmtree(cache)  # the cache is rebuilt for another input size
    assert (
        _label(
            bag, tmp_path / "b", "strategy=[traj]", f"cache={cache}", "backbone.input_size=[96,96]"
        )
        == 0
    )
    rc = cli.main(["train", "strategy=traj", f"labels={tmp_path / 'a'}", *SMALL[1:]])
    assert rc == 2
    assert (
        "were made with features of efficientnet_lite0 (input [64, 64])" in capsys.readouterr().err
    )


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["train", "strategy=traj", "train.epochs=0"], "train.epochs must be 1 or more, got 0"),
        (["train", "strategy=traj", "train.lr=-1"], "train.lr must be > 0, got -1.0"),
        (["train", "strategy=traj", "train.batch_size=0"], "train.batch_size must be 1 or more"),
        (["train", "strategy=traj", "max_patches=-1"], "max_patches must be 0 (all) or more"),
        (["eval", "driven-cost", "horizon_s=-1", "every=0"], "horizon_s must be > 0 seconds"),
        (["eval", "driven-cost", "tie_weight=2"], "tie_weight must be in [0, 1], got 2.0"),
        (["eval", "zero-shot", "threshold=1.5"], "threshold must be in [0, 1], got 1.5"),
        (["eval", "zero-shot", "max_frames=-2"], "max_frames must be 0 (all) or more, got -2"),
    ],
)
def test_train_and_eval_refuse_a_bad_number_before_any_work(
    args, expected, tmp_path, capsys, monkeypatch
) -> None:
    """Before labels, logs or heads are read: none of the paths given here exist."""
    missing = tmp_path / "missing"
    paths = [f"labels={missing}"] if args[0] == "train" else [f"heads=[{missing}]"]
    paths += [f"data={missing}"] if args[0] == "eval" else []
    assert cli.main([*args, *paths, *SMALL[1:]]) == 2
    err = capsys.readouterr().err
    assert err.startswith("flint: error:") and "Traceback" not in err, err
    assert expected in err
    if args == ["eval", "driven-cost", "horizon_s=-1", "every=0"]:
        assert "every must be 1 or more, got 0" in err  # every broken rule, in one line


def test_train_refuses_an_output_it_cannot_write_before_training(make_bag, tmp_path, capsys):
    bag = make_bag(n_frames=25)
    assert _label(bag, tmp_path / "labels", "strategy=[traj]") == 0
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where the heads' folder would go")
    out = blocker / "traj.safetensors"
    rc = cli.main(
        ["train", "strategy=traj", f"labels={tmp_path / 'labels'}", f"out={out}", *SMALL[1:]]
    )
    assert rc == 2
    assert f"cannot write out={out}: {blocker} is a file, not a folder" in capsys.readouterr().err


def test_a_head_that_cannot_be_saved_is_an_output_error(tmp_path) -> None:
    from flint.core.errors import OutputError
    from flint.core.heads import TraversabilityMLP
    from flint.io.checkpoint import HeadMetadata, save_head

    blocker = tmp_path / "blocker"
    blocker.write_text("a file where the folder would go")
    with pytest.raises(OutputError, match="cannot write"):
        save_head(blocker / "h.safetensors", TraversabilityMLP(8), HeadMetadata("b", 8, "traj"))


def test_eval_refuses_a_file_that_is_no_flint_checkpoint(tmp_path, capsys) -> None:
    fake = tmp_path / "head.safetensors"
    fake.write_bytes(b"not a checkpoint at all")
    rc = cli.main(["eval", "zero-shot", f"heads=[{fake}]", f"data={tmp_path}", *SMALL[1:]])
    assert rc == 2
    assert str(fake) in capsys.readouterr().err


def test_eval_refuses_a_rellis_tree_without_labels(tmp_path, capsys) -> None:
    from flint.core.heads import TraversabilityMLP
    from flint.io.checkpoint import HeadMetadata, save_head

    meta = HeadMetadata("efficientnet_lite0", 472, "traj")
    path = save_head(tmp_path / "h.safetensors", TraversabilityMLP(472), meta)
    tree = tmp_path / "rellis" / "00000" / "pylon_camera_node"
    tree.mkdir(parents=True)
    (tree / "frame000000-1581624663_149.jpg").write_bytes(b"")  # an image, and no label beside it
    rc = cli.main(
        ["eval", "zero-shot", f"heads=[{path}]", f"data={tmp_path / 'rellis'}", *SMALL[1:]]
    )
    assert rc == 2
    assert "no RELLIS-3D images found" in capsys.readouterr().err


def test_labelling_a_run_in_chunks_gives_the_same_shards_byte_for_byte(
    make_bag, tmp_path, monkeypatch
) -> None:
    """chunk_frames=N splits a run's labelling into tasks of N frames; joined, the shard and its
    counts are exactly those of the run labelled whole, the chunk files are gone, and a job
    stopped with some chunks done goes on from them."""
    from flint.plugins.commands import label as label_cmd

    bag = make_bag(n_frames=40)
    whole, chunked, resumed = tmp_path / "whole", tmp_path / "chunked", tmp_path / "resumed"
    assert _label(bag, whole, "strategy=[traj]") == 0
    assert _label(bag, chunked, "strategy=[traj]", "chunk_frames=7") == 0
    name = f"{bag.path.name}.safetensors"
    shard = Path("labels") / "traj" / name
    assert (chunked / shard).read_bytes() == (whole / shard).read_bytes()
    side = shard.with_suffix(".json")
    assert (chunked / side).read_text() == (whole / side).read_text()
    assert _summary(chunked)["strategies"] == _summary(whole)["strategies"]
    assert not list((chunked / "labels" / "traj" / ".chunks").iterdir())

    # stopped after the chunks, before joining them: 6 chunk shards on disk, no run shard
    monkeypatch.setattr(label_cmd, "join_chunks", lambda *a, **k: None)
    assert _label(bag, resumed, "strategy=[traj]", "chunk_frames=7") == 0
    chunks = sorted((resumed / "labels" / "traj" / ".chunks").glob("*.safetensors"))
    assert len(chunks) == 6 and not (resumed / shard).exists()
    chunks[2].unlink()  # one chunk lost with its worker
    monkeypatch.undo()
    assert _label(bag, resumed, "strategy=[traj]", "chunk_frames=7") == 0
    assert (resumed / shard).read_bytes() == (whole / shard).read_bytes()


def _timeline(path: Path) -> list[str]:
    """The events of a FLINT_TIMELINE file, in time order (flint/executor/timeline.py)."""
    rows = [line.split(" ", 2) for line in path.read_text().splitlines()]
    return [event.split(" [cpu")[0] for _, _, event in sorted(rows, key=lambda r: float(r[0]))]


def test_the_fit_starts_once_the_training_runs_features_are_in(
    make_bag, tmp_path, monkeypatch
) -> None:
    """The dataset-level fit (stego) waits for the training runs' features alone: their tasks
    go first and the fit runs as soon as they are done, before the validation run's features
    (on a cluster those are extracted while the driver fits)."""
    pytest.importorskip("flint_stego", reason="flint-stego fits on the training runs")
    bags = [make_bag(n_frames=30) for _ in range(3)]
    timeline = tmp_path / "timeline"
    monkeypatch.setenv("FLINT_TIMELINE", str(timeline))
    out = tmp_path / "out"
    opts = [f"source.{k}={v}" for k, v in bags[0].source_options().items() if k != "path"]
    data = "data=[" + ",".join(str(b.path) for b in bags) + "]"
    args = ["label", data, f"out={out}", *SMALL, *opts, "strategy=[traj,stego]"]
    assert cli.main([*args, "strategy.stego.method=kmeans", "fit_frames=20"]) == 0
    split = json.loads((out / "split.json").read_text())
    assert len(split["train"]) == 2 and len(split["val"]) == 1
    events = _timeline(timeline)
    fit = events.index("driver: fit of stego done")
    for run in split["train"]:
        assert events.index(f"features {run}: first batch") < fit
    assert events.index(f"features {split['val'][0]}: first batch") > fit


@pytest.mark.parametrize(
    "broken", ["report eval.json", "report summary.json", "train summary.json"]
)
def test_a_corrupt_json_file_is_an_error_line_naming_it(broken, tmp_path, capsys) -> None:
    what, name = broken.split()
    folder = tmp_path / "results"
    folder.mkdir()
    (folder / name).write_text('{"truncated": ')
    if what == "report":
        key = "eval" if name == "eval.json" else "labels"
        args = ["report", f"{key}={folder}", f"out={tmp_path / 'r.html'}"]
    else:
        args = ["train", "strategy=traj", f"labels={folder}", f"out={tmp_path / 'h.safetensors'}"]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("flint: error:") and "Traceback" not in err, err
    assert f"{folder / name} is not readable JSON" in err


def test_a_corrupt_feature_cache_record_names_the_folder_to_delete(tmp_path) -> None:
    from flint.core.errors import ConfigError
    from flint.label.cache import CACHE_FILE, FeatureCache
    from flint.testing import FakeBackbone

    (tmp_path / CACHE_FILE).write_bytes(b"\x00\x01 not json")
    with pytest.raises(ConfigError, match="delete that cache folder or pass another cache="):
        FeatureCache(tmp_path, FakeBackbone())
