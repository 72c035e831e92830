"""``flint label`` through a real Ray cluster: the same bytes as the local executor, through a
killed worker, a restarted driver and runs that fail on bad input.

The cluster is what docs/cluster.md describes, on loopback only: ``ray start --head`` (no
CPUs, no dashboard) and two ``ray start --address`` worker nodes of one CPU each, their own
temp folder, a fresh auth token, usage stats off; every process is ended by its id afterwards.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from flint import cli

ray = pytest.importorskip("ray", reason="executor=ray needs Ray: pip install 'flint[ray]'")
pytest.importorskip("flint_sim", reason="the simulator records the logs (flint-sim)")
pytest.importorskip("flint_stego", reason="labels with every strategy (flint-stego)")
pytest.importorskip("flint_sam3", reason="labels with every strategy (flint-sam3)")

import torch  # noqa: E402
from flint_sim.config import CameraConfig, RecordConfig, load_biome  # noqa: E402
from flint_sim.recorder import record  # noqa: E402

from flint.label.store import read_tensors  # noqa: E402

HEAD_IP = "127.0.0.2"
"""Loopback, and not "127.0.0.1": Ray swaps that one for the machine's network address."""
WORLD: dict[str, Any] = {  # a compact world (plugins/sim/tests use the same)
    "size_m": 70.0,
    "terrain_cells": 64,
    "texture_px": 512,
    "trees": 40,
    "bushes": 30,
    "rocks": 12,
    "logs": 6,
    "puddles": 6,
    "mud_patches": 6,
    "obstacle_band_m": 15.0,
    "trail": {"radius_m": 20.0},
}
LABEL = [
    "strategy=[traj,sam3,stego,hltm]",
    "strategy.stego.method=kmeans",
    "backbone.input_size=[96,96]",
    "progress=false",
    "log_level=WARNING",
]
GOOD = ("arid_c", "forest_a", "meadow_b")
BAD = {
    "short": "shorter than the 2.0 s horizon",  # fails in its labels task, on a worker
    "zz_corrupt": "truncated or corrupt",  # fails in its features task
}


# --- the cluster -------------------------------------------------------------------------------


@dataclass
class Cluster:
    address: str
    env: dict[str, str]
    temp: str
    procs: list[subprocess.Popen[bytes]] = field(default_factory=list)
    logs: list[Path] = field(default_factory=list)

    def start(self, *args: str) -> None:
        """``ray start --block`` (its node lives as long as that process), output to a log."""
        exe = Path(sys.executable).with_name("ray")
        log = Path(self.temp) / f"start-{len(self.procs)}.log"
        cmd = [str(exe), "start", "--block", "--disable-usage-stats", *args]
        with open(log, "wb") as out:
            self.procs.append(
                subprocess.Popen(cmd, env=self.env, stdout=out, stderr=subprocess.STDOUT)
            )
        self.logs.append(log)

    def check_alive(self) -> None:
        for proc, log in zip(self.procs, self.logs, strict=True):
            if proc.poll() is not None:
                raise RuntimeError(f"`ray start` exited ({proc.returncode}): {log.read_text()}")

    def raylet_pids(self) -> set[int]:
        """The raylets of this cluster's nodes (children of its ``ray start`` processes)."""
        ours = {p.pid for p in self.procs}
        return {pid for pid, ppid, cmd in _processes() if ppid in ours and "raylet" in cmd}


def _processes() -> Iterator[tuple[int, int, str]]:
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        yield int(entry.name), ppid, cmd


def _wait_for_head(cluster: Cluster, timeout_s: float = 60) -> None:
    host, port = cluster.address.split(":")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        cluster.check_alive()
        try:
            with socket.create_connection((host, int(port)), timeout=1):
                return
        except OSError:
            time.sleep(0.2)
    raise TimeoutError(f"the test cluster's head did not listen in {timeout_s} s")


def _wait_for_cpus(cluster: Cluster, cpus: float, timeout_s: float = 90) -> None:
    """Until the cluster has ``cpus`` CPUs (this process connects as a driver meanwhile)."""
    ray.init(address=cluster.address, logging_level="ERROR")
    try:
        deadline = time.monotonic() + timeout_s
        while ray.cluster_resources().get("CPU", 0) < cpus:
            cluster.check_alive()
            if time.monotonic() > deadline:
                raise TimeoutError(f"the test cluster did not reach {cpus} CPUs in {timeout_s} s")
            time.sleep(0.2)
    finally:
        ray.shutdown()


@pytest.fixture(scope="module")
def cluster() -> Iterator[Cluster]:
    temp = tempfile.mkdtemp(prefix="flray")  # short: Ray's socket paths must fit 107 bytes
    env = {
        **os.environ,
        "RAY_USAGE_STATS_ENABLED": "0",
        "RAY_AUTH_TOKEN": secrets.token_hex(32),
        "RAY_ADDRESS": "",
        "FLINT_TIMELINE": str(Path(temp) / "timeline"),  # the workers' marks (one file)
    }
    port = 6300 + secrets.randbelow(600)
    c = Cluster(f"{HEAD_IP}:{port}", env, temp)
    saved = {k: os.environ.get(k) for k in ("RAY_USAGE_STATS_ENABLED", "RAY_AUTH_TOKEN")}
    os.environ.update({k: env[k] for k in saved})  # the driver: the tests' own process
    try:
        c.start(
            "--head",
            f"--node-ip-address={HEAD_IP}",
            f"--port={port}",
            "--num-cpus=0",
            "--include-dashboard=false",
            f"--temp-dir={temp}",
        )
        _wait_for_head(c)
        for cpus in (1, 2):  # one after the other: nodes starting together race for ports
            c.start("--address", c.address, "--num-cpus=1", "--dashboard-agent-listen-port=0")
            _wait_for_cpus(c, cpus)
        yield c
    finally:
        for proc in reversed(c.procs):
            proc.send_signal(signal.SIGTERM)  # `ray start --block` stops its node's processes
        for proc in c.procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        shutil.rmtree(temp, ignore_errors=True)


# --- logs and the local reference --------------------------------------------------------------


def _record(folder: Path, name: str, biome: str, seed: int, duration: float) -> None:
    cfg = RecordConfig(
        out=str(folder / name),
        seed=seed,
        duration=duration,
        world=load_biome(biome, WORLD),
        camera=CameraConfig(width=160, height=85),
    )
    record(cfg)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("logs")
    for name, seed in zip(GOOD, (31, 32, 33), strict=True):
        _record(folder, name, name.split("_")[0], seed, 4.0)  # 2 s of frames with a 2 s future
    _record(folder, "short", "forest", 34, 1.5)
    (folder / "zz_corrupt").mkdir()
    (folder / "zz_corrupt" / "zz_corrupt.mcap").write_bytes(b"not an mcap file at all")
    return folder


def _label(logs: Path, out: Path, *extra: str) -> int:
    return cli.main(["label", f"data={logs}", f"out={out}", *LABEL, *extra])


def _on(cluster: Cluster, *extra: str) -> list[str]:
    return ["executor=ray", f"executor.address={cluster.address}", *extra]


LOCAL_WALL_S: dict[str, float] = {}
"""Wall time of the local reference run (for the scaling figures)."""


@pytest.fixture(scope="module")
def local(logs: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("local")
    t0 = time.perf_counter()
    assert _label(logs, out) == 1  # the two bad logs fail; the others are labelled
    LOCAL_WALL_S["local"] = time.perf_counter() - t0
    return out


def _files(out: Path) -> dict[str, bytes]:
    """Every file the job wrote that a reader sees (temporary names start with a dot)."""
    return {
        str(p.relative_to(out)): p.read_bytes()
        for p in sorted(out.rglob("*"))
        if p.is_file() and not p.name.startswith(".") and p.name != "summary.json"
    }


def _assert_same_as_local(out: Path, local: Path) -> None:
    mine, theirs = _files(out), _files(local)
    assert sorted(mine) == sorted(theirs)
    assert any(k.startswith("labels/stego/") for k in mine) and len(mine) > 20
    for name, data in theirs.items():
        assert mine[name] == data, f"{name} differs from the local executor's"
    a, b = (json.loads((d / "summary.json").read_text()) for d in (out, local))
    assert a["strategies"] == b["strategies"] and a["split"] == b["split"]
    assert a["failed"] == b["failed"]


# --- the tests ---------------------------------------------------------------------------------


def test_ray_labels_in_chunks_are_the_local_bytes_and_bad_logs_fail_alone(
    cluster: Cluster, logs: Path, local: Path, tmp_path: Path
) -> None:
    out = tmp_path / "ray"
    # in chunks of 12 frames (the 4 s logs have 40): the local run labels each run whole
    assert _label(logs, out, *_on(cluster), "chunk_frames=12") == 1
    _assert_same_as_local(out, local)
    failed = json.loads((out / "summary.json").read_text())["failed"]
    assert sorted(failed) == sorted(BAD)
    for run, message in BAD.items():
        assert message in failed[run]
    for run in GOOD:
        assert (out / "labels" / "sam3" / f"{run}.safetensors").is_file()


def _task_processes(cluster: Cluster) -> list[int]:
    """Worker processes of this cluster running a FLINT task now (Ray titles them so)."""
    raylets = cluster.raylet_pids()
    return [
        pid
        for pid, ppid, cmd in _processes()
        if ppid in raylets and cmd.startswith("ray::_run_on_worker")
    ]


class _Killer(threading.Thread):
    """SIGKILLs ``count`` worker processes of the cluster while they run a task."""

    def __init__(self, cluster: Cluster, count: int) -> None:
        super().__init__(daemon=True)
        self.cluster, self.count = cluster, count
        self.killed: list[int] = []
        self.stop = threading.Event()

    def run(self) -> None:
        while len(self.killed) < self.count and not self.stop.is_set():
            for pid in _task_processes(self.cluster):
                if pid not in self.killed and len(self.killed) < self.count:
                    time.sleep(0.2)  # well inside the task
                    os.kill(pid, signal.SIGKILL)
                    self.killed.append(pid)
            time.sleep(0.02)


def test_a_worker_killed_mid_task_is_retried_and_the_result_is_the_local_one(
    cluster: Cluster, logs: Path, local: Path, tmp_path: Path
) -> None:
    killer = _Killer(cluster, count=2)
    killer.start()
    try:
        rc = _label(logs, tmp_path / "killed", *_on(cluster, "executor.max_retries=4"))
    finally:
        killer.stop.set()
        killer.join()
    assert len(killer.killed) >= 2, "no worker was killed while it ran a task"
    assert rc == 1
    _assert_same_as_local(tmp_path / "killed", local)


def test_a_restarted_driver_resumes_from_the_finished_tasks(
    cluster: Cluster, logs: Path, local: Path, tmp_path: Path
) -> None:
    out = tmp_path / "restarted"
    flint = Path(sys.executable).with_name("flint")
    args = [str(flint), "label", f"data={logs}", f"out={out}", *LABEL, *_on(cluster)]
    driver = subprocess.Popen(args, env=cluster.env)
    shards = out / "labels" / "traj"
    deadline = time.monotonic() + 120
    while driver.poll() is None and time.monotonic() < deadline:
        if shards.is_dir() and any(shards.glob("[!.]*.safetensors")):
            break
        time.sleep(0.02)
    assert driver.poll() is None, "the driver ended before it could be killed"
    driver.send_signal(signal.SIGKILL)
    driver.wait()
    finished = {p: p.stat().st_mtime_ns for p in out.rglob("[!.]*.safetensors")}
    assert finished and len(finished) < len(_files(local))
    assert _label(logs, out, *_on(cluster)) == 1
    _assert_same_as_local(out, local)
    assert all(p.stat().st_mtime_ns == t for p, t in finished.items()), "finished work redone"


def test_scaling_tasks_per_second_on_one_and_two_workers(
    cluster: Cluster, logs: Path, local: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Prints tasks/s of the local executor and of Ray with one and two tasks at a time, and
    Ray's overhead per task. Two shared cores: two workers cannot reach 2x (the driver and the
    cluster's own processes share them)."""
    tasks = (len(GOOD) + len(BAD)) + (len(GOOD) + 1)  # features of every run, labels but corrupt
    walls = dict(LOCAL_WALL_S)
    for name, extra in (
        ("ray, 1 worker", _on(cluster, "executor.max_in_flight=1")),
        ("ray, 2 workers", _on(cluster)),
    ):
        out = tmp_path / name.replace(", ", "_").replace(" ", "_")
        t0 = time.perf_counter()
        assert _label(logs, out, *extra) == 1
        walls[name] = time.perf_counter() - t0
        _assert_same_as_local(out, local)
    with capsys.disabled():
        print(f"\nscaling: {tasks} tasks ({len(GOOD)} 4 s logs + 2 bad), 2 shared cores")
        for name, wall in walls.items():
            print(f"  {name:<22} {wall:6.1f} s  {tasks / wall:5.2f} tasks/s")
        per_task = (walls["ray, 1 worker"] - walls["local"]) / tasks
        print(f"  ray overhead vs local: {per_task * 1000:+.0f} ms per task (startup included)")
        print(f"  2 workers vs 1: {walls['ray, 1 worker'] / walls['ray, 2 workers']:.2f}x")


def _marks(path: Path) -> dict[int, list[tuple[float, str]]]:
    """Each process's (time, event) in a FLINT_TIMELINE file, in time order."""
    marks: dict[int, list[tuple[float, str]]] = {}
    for line in path.read_text().splitlines():
        t, pid, event = line.split(" ", 2)
        marks.setdefault(int(pid), []).append((float(t), event.split(" [cpu")[0]))
    return {pid: sorted(events) for pid, events in marks.items()}


WARM_UP = "worker: warm-up starts (arguments unpickled)"
SETUP = "worker: setup done"


def test_workers_build_the_job_before_its_first_task(
    cluster: Cluster, logs: Path, local: Path, tmp_path: Path
) -> None:
    """As soon as the driver connects, each worker builds the backbone and strategies in a
    warm-up task (while the driver builds its own): the job's first task starts on them built,
    and no worker builds them twice."""
    timeline = Path(cluster.env["FLINT_TIMELINE"])
    timeline.write_text("")
    assert _label(logs, tmp_path / "warm", *_on(cluster)) == 1
    _assert_same_as_local(tmp_path / "warm", local)
    first_task: dict[int, float] = {}  # worker -> when its first task started
    for pid, events in _marks(timeline).items():
        tasks = [t for t, e in events if e.startswith("worker: task ")]
        if not tasks:
            continue
        first_task[pid] = tasks[0]
        names = [e for _, e in events]
        assert names.count(SETUP) == 1, names
        if WARM_UP in names:
            assert next(t for t, e in events if e == SETUP) < tasks[0], names
    assert first_task, "no worker marked a task"
    first = min(first_task, key=first_task.__getitem__)
    assert any(e == WARM_UP for _, e in _marks(timeline)[first])


def test_the_command_line_connects_and_preloads_the_workers_before_the_command(
    cluster: Cluster, logs: Path, local: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Given executor=ray, ``flint`` connects to the cluster its overrides name before it
    loads the plugins, and each task slot's worker imports FLINT meanwhile (a preload task);
    the command takes that connection over (and closes it), with the same bytes as local."""
    timeline = Path(cluster.env["FLINT_TIMELINE"])
    timeline.write_text("")
    monkeypatch.setenv("FLINT_TIMELINE", str(timeline))  # the driver (this process) marks too
    assert _label(logs, tmp_path / "early", *_on(cluster)) == 1
    _assert_same_as_local(tmp_path / "early", local)
    assert not ray.is_initialized()
    marks = _marks(timeline)
    driver = [e for _, e in marks[os.getpid()]]
    assert driver.index("driver: 2 preload task(s) submitted") < driver.index(
        "driver: command starts"
    ), driver
    assert "driver: ray.init" not in driver[driver.index("driver: command starts") :], driver
    preloaded = [
        pid
        for pid, events in marks.items()
        if (events and "worker: preload done" in [e for _, e in events])
    ]
    assert len(preloaded) == 2, marks


def test_an_early_connection_no_command_takes_over_is_dropped(
    cluster: Cluster, logs: Path, tmp_path: Path
) -> None:
    """A command line that connected early but fails before its command runs (a misspelled
    strategy) says why and leaves no connection behind."""
    assert _label(logs, tmp_path / "bad", *_on(cluster), "strategy=[trajj]") == 2
    assert not ray.is_initialized()


def test_a_ray_started_for_the_job_runs_its_workers_at_the_local_priority(
    cluster: Cluster, logs: Path, local: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """executor.address='' starts a Ray of its own (1 CPU here) whose workers run at
    executor.niceness (0, where Ray's default of 15 lets every other process go first)."""
    timeline = tmp_path / "timeline"
    monkeypatch.setenv("FLINT_TIMELINE", str(timeline))  # its workers inherit this process's
    assert _label(logs, tmp_path / "own", "executor=ray", "executor.local_cpus=1") == 1
    _assert_same_as_local(tmp_path / "own", local)
    niceness = {e for events in _marks(timeline).values() for _, e in events if "niceness" in e}
    assert niceness == {"worker: niceness 0"}


def test_an_unreachable_address_says_so(logs: Path, tmp_path: Path, capsys: Any) -> None:
    rc = _label(logs, tmp_path / "o", "executor=ray", "executor.address=127.0.0.1:9")
    assert rc == 2
    assert "executor.address=127.0.0.1:9: no Ray cluster is reachable there" in (
        capsys.readouterr().err
    )


ARENA = [
    "world.size_m=70",
    "world.terrain_cells=64",
    "world.texture_px=512",
    "world.trees=40",
    "world.trail.radius_m=20",
    "camera.width=160",
    "camera.height=85",
    "route_m=12",
    "seeds=[0,1]",
    "progress=false",
]


def _arena_metrics(out: Path) -> dict[str, Any]:
    report = json.loads((out / "arena.json").read_text())
    untimed = [
        {k: v for k, v in r.items() if k not in ("wall_s", "perception_ms_median")}
        for r in report["runs"]
    ]
    return {"heads": report["heads"], "runs": untimed, "failed": report["failed"]}


def test_arena_runs_on_the_cluster_give_the_local_metrics(cluster: Cluster, tmp_path: Path) -> None:
    """One task per head x seed; the cluster's runs equal the local ones to the last digit."""
    assert cli.main(["arena", *ARENA, f"out={tmp_path / 'local'}"]) == 0
    assert cli.main(["arena", *ARENA, f"out={tmp_path / 'ray'}", *_on(cluster)]) == 0
    local, ray = _arena_metrics(tmp_path / "local"), _arena_metrics(tmp_path / "ray")
    assert local == ray
    assert len(local["runs"]) == 4 and not local["failed"]
    for run in sorted((tmp_path / "local" / "runs").glob("*.safetensors")):
        mine = read_tensors(tmp_path / "ray" / "runs" / run.name)[0]["track"]
        assert torch.equal(mine, read_tensors(run)[0]["track"])


def _eval_metrics(out: Path) -> dict[str, Any]:
    """eval.json less what measures the process rather than the heads (its memory)."""
    report = json.loads((out / "eval.json").read_text())
    report["driven_cost"].pop("peak_rss_mb")
    return report


def test_driven_cost_on_the_cluster_gives_the_local_metrics(
    cluster: Cluster, logs: Path, local: Path, tmp_path: Path
) -> None:
    """One task per log; the cluster's eval.json equals the local one to the last digit."""
    head = tmp_path / "traj.safetensors"
    train = ["train", "strategy=traj", f"labels={local}", f"out={head}", "train.epochs=2"]
    assert cli.main([*train, *LABEL[3:]]) == 0
    runs = ",".join(str(logs / name) for name in GOOD)
    args = ["eval", "driven-cost", f"heads=[{head}]", f"data=[{runs}]", "every=2", *LABEL[2:]]
    assert cli.main([*args, f"out={tmp_path / 'local'}"]) == 0
    assert cli.main([*args, f"out={tmp_path / 'ray'}", *_on(cluster)]) == 0
    mine, theirs = _eval_metrics(tmp_path / "ray"), _eval_metrics(tmp_path / "local")
    assert mine == theirs
    assert set(mine["driven_cost"]["heads"]) >= {"traj", "random"}
