"""flint label on simulator logs: the acceptance of the labelling half of the method.

traj positives lie on traversable ground; propagation (sam3 with the oracle) covers more of the
traversable surface than the corridor alone; the hood is found when the camera sees the robot
and not otherwise; a killed run resumes to the same bytes as a clean one.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from flint import cli
from flint.io.bag_source import BagSource
from flint.label.store import read_tensors
from flint_sim.config import CameraConfig, RecordConfig
from flint_sim.ontology import C
from flint_sim.recorder import record

pytest.importorskip("flint_traj")
pytest.importorskip("flint_sam3")
pytest.importorskip("flint_stego")

STRATEGIES = "strategy=[traj,sam3,stego,hltm]"
COMMON = ["progress=false", "log_level=WARNING"]


def _record(folder: Path, name: str, seed: int, world: Any, **camera: Any) -> Path:
    cfg = RecordConfig(
        out=str(folder / name),
        seed=seed,
        duration=7.0,
        world=world,
        camera=CameraConfig(width=256, height=136, **camera),
    )
    record(cfg)
    return Path(cfg.out)


@pytest.fixture(scope="module")
def logs(tmp_path_factory, world_factory) -> Path:
    folder = tmp_path_factory.mktemp("logs")
    _record(folder, "forest_a", 21, world_factory("forest"))
    _record(folder, "meadow_b", 22, world_factory("meadow"))
    return folder


@pytest.fixture(scope="module")
def labelled(logs, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("labels")
    rc = cli.main(["label", f"data={logs}", f"out={out}", STRATEGIES, *COMMON])
    assert rc == 0
    return out


def _summary(out: Path) -> dict[str, Any]:
    return json.loads((out / "summary.json").read_text())


def test_traj_positives_fall_on_traversable_ground(labelled) -> None:
    traj = _summary(labelled)["strategies"]["traj"]
    print("traj", traj)
    assert traj["frames"] > 50 and traj["positive"] > 0
    assert traj["positive_precision"] >= 0.95


def test_propagation_covers_more_than_the_corridor(labelled) -> None:
    s = _summary(labelled)["strategies"]
    print({k: (v.get("coverage"), v.get("positive_precision")) for k, v in s.items()})
    assert s["sam3"]["coverage"] > s["traj"]["coverage"]
    assert s["stego"]["coverage"] > s["traj"]["coverage"]
    assert s["sam3"]["upper_bound"] is True and s["sam3"]["segmenter"] == "oracle"
    assert "upper_bound" not in s["traj"]


def test_the_split_is_by_run(labelled) -> None:
    split = json.loads((labelled / "split.json").read_text())
    assert sorted(split["train"] + split["val"]) == ["forest_a", "meadow_b"]
    assert split["train"] and split["val"]


def _hood(out: Path, run: str) -> np.ndarray | None:
    cache = next((out / "features").iterdir())
    tensors, _ = read_tensors(cache / f"{run}.safetensors")
    return tensors["hood"].numpy().astype(bool) if "hood" in tensors else None


def test_the_hood_is_the_robot_seen_by_the_camera(labelled, logs) -> None:
    hood = _hood(labelled, "forest_a")
    assert hood is not None
    source = BagSource(
        BagSource.Config(
            path=str(logs / "forest_a"),
            ground_truth_topics={"semantic": "/gt/semantic"},
            max_frames=10,
        )
    )
    ious = []
    for frame in source.frames():
        ego = frame.ground_truth["semantic"] == C.EGO
        ious.append((ego & hood).sum() / (ego | hood).sum())
    assert min(ious) > 0.8, ious


def test_no_hood_when_the_camera_does_not_see_the_robot(tmp_path, world_factory) -> None:
    folder = tmp_path / "logs"
    # mounted ahead of the bumper, the camera sees only the ground
    _record(folder, "front", 23, world_factory("forest"), x_m=0.6)
    out = tmp_path / "out"
    assert cli.main(["label", f"data={folder}", f"out={out}", "strategy=[hltm]", *COMMON]) == 0
    assert _hood(out, "front") is None


def test_a_killed_run_resumes_to_the_bytes_of_a_clean_run(logs, labelled, tmp_path) -> None:
    flint = Path(sys.executable).with_name("flint")
    cache = next((labelled / "features").iterdir())  # features are shared: only labels differ
    args = [f"data={logs}", STRATEGIES, f"cache={cache}", *COMMON]
    out = tmp_path / "killed"
    proc = subprocess.Popen([str(flint), "label", f"out={out}", *args])
    first = out / "labels" / "traj" / "forest_a.safetensors"
    deadline = time.monotonic() + 300
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "labels" / "traj" / "meadow_b.safetensors").exists()
    assert subprocess.run([str(flint), "label", f"out={out}", *args]).returncode == 0
    for clean in sorted((labelled / "labels").rglob("*.safetensors")):
        resumed = out / clean.relative_to(labelled)
        assert resumed.read_bytes() == clean.read_bytes(), clean.relative_to(labelled)


def test_chunked_labels_equal_the_whole_runs_with_ground_truth(logs, labelled, tmp_path) -> None:
    """chunk_frames (tasks of a few frames for a heavy segmenter): every strategy's shard and
    its ground-truth counts (float sums) come out exactly as labelling each run whole."""
    cache = next((labelled / "features").iterdir())
    out = tmp_path / "chunked"
    args = [f"data={logs}", STRATEGIES, f"cache={cache}", f"out={out}", "chunk_frames=16"]
    assert cli.main(["label", *args, *COMMON]) == 0
    clean = sorted((labelled / "labels").rglob("*.safetensors"))
    assert len(clean) >= 8
    for path in clean:
        rel = path.relative_to(labelled)
        assert (out / rel).read_bytes() == path.read_bytes(), rel
        side = rel.with_suffix(".json")
        if (labelled / side).exists():
            assert (out / side).read_text() == (labelled / side).read_text(), side
    assert _summary(out)["strategies"] == _summary(labelled)["strategies"]


# --- train, eval and the report on the same labels ------------------------------------------


def _train(labelled: Path, heads: Path, strategy: str, *extra: str) -> dict[str, Any]:
    out = heads / f"{strategy}{'_permuted' if extra else ''}.safetensors"
    args = ["train", f"strategy={strategy}", f"labels={labelled}", f"out={out}", *COMMON]
    assert cli.main([*args, "train.epochs=3", *extra]) == 0
    return json.loads(out.with_suffix(".json").read_text())


@pytest.fixture(scope="module")
def heads(labelled, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("heads")
    for strategy in ("traj", "hltm"):
        _train(labelled, folder, strategy)
    return folder


def test_a_trained_head_beats_a_constant_and_a_shuffled_label_head(labelled, heads) -> None:
    trained = json.loads((heads / "hltm.json").read_text())["val_auroc"]
    shuffled = _train(labelled, heads, "hltm", "permute_labels=true")["val_auroc"]
    print("held-out AUROC: trained", trained, "shuffled labels", shuffled, "constant 0.5")
    assert trained > 0.8  # a constant predictor scores 0.5
    assert abs(shuffled - 0.5) < 0.15 and trained > shuffled + 0.2


@pytest.fixture(scope="module")
def rellis(tmp_path_factory, world_factory) -> Path:
    folder = tmp_path_factory.mktemp("rellis")
    cfg = RecordConfig(
        out=str(folder / "log"),
        seed=24,
        duration=3.0,
        world=world_factory("arid"),
        camera=CameraConfig(width=256, height=136),
        rellis_out=str(folder / "tree"),
        rellis_every=3,
    )
    record(cfg)
    return folder / "tree"


@pytest.fixture(scope="module")
def evaluated(heads, rellis, logs, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("eval")
    names = f"heads=[{heads / 'traj.safetensors'},{heads / 'hltm.safetensors'}]"
    assert cli.main(["eval", "zero-shot", names, f"data={rellis}", f"out={out}", *COMMON]) == 0
    args = ["eval", "driven-cost", names, f"data=[{logs / 'forest_a'}]", f"out={out}", "every=2"]
    assert cli.main([*args, *COMMON]) == 0
    return out


def test_eval_json_has_every_head_figure(evaluated) -> None:
    ev = json.loads((evaluated / "eval.json").read_text())
    for head in ("traj", "hltm"):
        assert set(ev["heads"][head]) >= {"auroc", "auprc", "iou", "driven_cost_percentile"}
    assert ev["heads"]["hltm"]["auroc"] > 0.6
    assert set(ev["zero_shot"]["metrics"]) == {"as_configured", "mud_puddle_traversable"}
    assert (evaluated / "zero_shot_curves.png").is_file()


def test_driven_cost_bounds_random_and_ground_truth(evaluated) -> None:
    rows = json.loads((evaluated / "eval.json").read_text())["driven_cost"]["heads"]
    print({k: v["mean"] for k, v in rows.items()})
    assert 30 < rows["random"]["mean"] < 70  # about 50 by construction, few frames here
    assert rows["ground_truth"]["mean"] < rows["random"]["mean"]


def test_the_report_renders_every_table_and_picture_in_a_browser(
    labelled, heads, evaluated, tmp_path
) -> None:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("needs Debian's chromium (apt-get install chromium)")
    page = tmp_path / "report.html"
    args = ["report", f"labels={labelled}", f"heads={heads}", f"eval={evaluated}", f"out={page}"]
    assert cli.main(args) == 0
    dom = subprocess.run(
        [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=5000",
         "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=120, check=True,
    ).stdout  # fmt: skip
    body = re.search(r"<body([^>]*)>", dom)
    assert body, dom[:500]
    attrs = dict(re.findall(r'data-(\w+)="(\d+)"', body.group(1)))
    assert int(attrs["images"]) >= 2 and attrs["loaded"] == attrs["images"], attrs
    assert int(attrs["tables"]) >= 5, attrs
    assert "Zero-shot" in dom and "Driven-cost percentile" in dom and "Labels from driving" in dom
