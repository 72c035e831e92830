"""flint arena: the closed loop on small worlds (the bounds through the API, the rest by CLI)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import torch

from flint.core.heads import TraversabilityMLP
from flint.core.ipm import GridSpec
from flint.io.checkpoint import HeadMetadata, save_head
from flint.plugins.planners import McpPlanner
from flint_sim.arena.config import DriveConfig, DrivenCost, InterventionRules, RouteConfig
from flint_sim.arena.episode import Episode, EpisodeSetup
from flint_sim.arena.metrics import KEYS, run_metrics
from flint_sim.arena.perception import ConstantPerception, GroundTruthPerception
from flint_sim.arena.route import Route
from flint_sim.config import CameraConfig, PhysicsConfig
from flint_sim.simulation import Simulation, world_seed
from flint_sim.terrain import generate_layout


def _conftest() -> Any:
    """The simulator tests' small worlds (conftest is not importable under importlib mode)."""
    spec = importlib.util.spec_from_file_location(
        "sim_conftest", Path(__file__).with_name("conftest.py")
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


SMALL_WORLD: dict[str, Any] = _conftest().SMALL_WORLD
small_world = _conftest().small_world
SEED, ROUTE_M = 0, 60.0
CAMERA = CameraConfig(width=160, height=85, rate_hz=2.0)


def setup(seed: int = SEED, route_m: float = ROUTE_M) -> EpisodeSetup:
    return EpisodeSetup(
        small_world(edge_hazards=0.8),  # most hazards at the trail's edge, where a route meets them
        seed,
        RouteConfig(length_m=route_m),
        CAMERA,
        PhysicsConfig(),
        DriveConfig(),
        InterventionRules(),
        DrivenCost(),
        lethal=65,
    )


@pytest.fixture(scope="module")
def bounds() -> dict[str, dict[str, Any]]:
    """The two bounds on the same world, seed and route."""
    out = {}
    for cls, name in ((GroundTruthPerception, "ground_truth"), (ConstantPerception, "constant")):
        result = Episode(setup(), cls(name, GridSpec(), (32, 32)), McpPlanner()).run()
        out[name] = run_metrics(result)
    return out


def test_the_ground_truth_head_completes_the_route_without_a_major_intervention(
    bounds: dict[str, dict[str, Any]],
) -> None:
    gt = bounds["ground_truth"]
    assert gt["completed"], gt
    assert gt["major"] == 0, gt["interventions_at"]
    assert gt["distance_m"] > 0.8 * ROUTE_M
    assert set(KEYS) <= set(gt)


def test_the_constant_cost_head_intervenes_more(bounds: dict[str, dict[str, Any]]) -> None:
    gt, const = bounds["ground_truth"], bounds["constant"]
    assert const["interventions"] > gt["interventions"], (const["by_kind"], gt["by_kind"])
    assert const["autonomy_pct"] < gt["autonomy_pct"] <= 100.0
    assert const["longest_stretch_m"] < gt["longest_stretch_m"]
    # a costmap that says nothing ranks the driven path like any other: every path ties
    assert const["driven_cost_percentile"] == pytest.approx(50.0)
    assert const["major"] + const["minor"] == const["interventions"]


def test_routes_follow_the_trail_and_project_lap_by_lap() -> None:
    route = Route("loop", np.array([[0, 0], [10, 0], [10, 10], [0, 10], [0, 0], [10, 0]]))
    assert route.length == pytest.approx(50.0)
    assert route.point_at(15.0) == pytest.approx([10.0, 5.0])
    s, d = route.project(np.array([5.0, 0.5]), near_s=45.0)  # second lap, not the first
    assert s == pytest.approx(45.0) and d == pytest.approx(0.5)
    s, _ = route.project(np.array([5.0, 0.5]), near_s=3.0)
    assert s == pytest.approx(5.0)


# --- through the command line -----------------------------------------------------------------


def world_args() -> list[str]:
    args = []
    for key, value in SMALL_WORLD.items():
        if isinstance(value, dict):
            args += [f"world.{key}.{k}={v}" for k, v in value.items()]
        else:
            args.append(f"world.{key}={value}")
    return args


def arena(tmp_path: Path, *args: str, out: str = "out") -> subprocess.CompletedProcess[str]:
    cmd = [
        sys.executable,
        "-m",
        "flint.cli",
        "arena",
        *world_args(),
        "camera.width=160",
        "camera.height=85",
        f"out={tmp_path / out}",
        "progress=false",
        *args,
    ]
    env = {**os.environ, "FLINT_CACHE_DIR": str(tmp_path / "cache")}
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)


def random_head(path: Path, backbone_id: str = "efficientnet_lite0", dim: int = 0) -> Path:
    from flint.plugins.backbones.efficientnet import EfficientNetLite0

    dim = dim or EfficientNetLite0.feature_dim
    torch.manual_seed(0)
    return save_head(path, TraversabilityMLP(dim), HeadMetadata(backbone_id, dim, "test"))


def comparable(report: dict[str, Any]) -> dict[str, Any]:
    """arena.json without what measures the machine (wall and perception times)."""
    runs = [
        {k: v for k, v in r.items() if k not in ("wall_s", "perception_ms_median")}
        for r in report["runs"]
    ]
    return {"heads": report["heads"], "runs": runs}


def test_identical_inputs_give_identical_metrics(tmp_path: Path) -> None:
    head = random_head(tmp_path / "random.safetensors")
    args = [f"heads=[{head}]", "baselines=[constant]", "route_m=20", "seed=1"]
    first, second = arena(tmp_path, *args, out="a"), arena(tmp_path, *args, out="b")
    assert first.returncode == 0, first.stderr[-3000:]
    assert second.returncode == 0, second.stderr[-3000:]
    a = json.loads((tmp_path / "a" / "arena.json").read_text())
    b = json.loads((tmp_path / "b" / "arena.json").read_text())
    assert comparable(a) == comparable(b)
    assert list(a["heads"]) == ["random", "constant"]
    assert a["heads"]["random"]["distance_m"] > 0
    assert set(a["keys"]) == set(KEYS) and all(set(KEYS) <= set(h) for h in a["heads"].values())
    assert (tmp_path / "a" / "trajectories_seed1.png").stat().st_size > 10_000
    assert "random" in first.stdout and "(lower bound)" in first.stdout
    assert "min per km" in first.stdout  # the run's own timing is printed
    again = arena(tmp_path, *args, out="a")  # a rerun finds its runs done and drives nothing
    assert again.returncode == 0 and "2 of 2 runs already done" in again.stdout
    assert comparable(json.loads((tmp_path / "a" / "arena.json").read_text())) == comparable(a)
    # the report shows the table and the trajectories
    page = tmp_path / "report.html"
    from flint import cli

    assert cli.main(["report", f"arena={tmp_path / 'a'}", f"out={page}"]) == 0
    text = page.read_text()
    assert "Closed loop (flint arena)" in text and "longest_stretch_m" in text
    assert text.count("data:image/png;base64") == 1 and "lower bound" in text


def refused(res: subprocess.CompletedProcess[str], tmp_path: Path, *words: str) -> None:
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    err = res.stderr
    assert "Traceback" not in err
    for word in words:
        assert word in err, err[-2000:]
    assert not (tmp_path / "out" / "arena.json").exists()


def test_a_head_of_another_backbone_is_refused_before_driving(tmp_path: Path) -> None:
    head = random_head(tmp_path / "dino.safetensors", "dinov3_vits16", 384)
    refused(arena(tmp_path, f"heads=[{head}]"), tmp_path, "dinov3_vits16")


def test_a_route_outside_the_world_is_refused(tmp_path: Path) -> None:
    res = arena(tmp_path, "route=waypoints", "waypoints=[[0,0],[500,0]]", "baselines=[constant]")
    refused(res, tmp_path, "outside the world", "waypoint 1")


def test_a_world_seed_that_cannot_host_the_route_is_refused(tmp_path: Path) -> None:
    world = small_world()
    streams = [np.random.default_rng(s) for s in world_seed(SEED, world.name).spawn(4)]
    layout = generate_layout(world, streams[0])
    with Simulation(world, SEED) as sim:
        start = sim.robot.T_world_base()[:2, 3]
        from flint_sim.arena.truth import WorldTruth

        truth = WorldTruth(layout, sim.scene.obstacles)
    deep = cv2.erode((~truth.raster).astype(np.uint8), np.ones((11, 11), np.uint8))
    iy, ix = np.nonzero(deep)  # well inside a hazard or an obstacle
    inside = np.abs(layout.texel_centres(iy, ix)).max(axis=1) < layout.size_m / 2 - 5
    hazard = layout.texel_centres(iy[inside][0], ix[inside][0])
    points = f"[[{start[0]:.2f},{start[1]:.2f}],[{hazard[0]:.2f},{hazard[1]:.2f}]]"
    res = arena(tmp_path, "route=waypoints", f"waypoints={points}", "baselines=[constant]")
    refused(res, tmp_path, "cannot host route waypoints", f"seed {SEED}")


def test_unknown_route_and_baselines_are_refused(tmp_path: Path) -> None:
    refused(arena(tmp_path, "route=ring"), tmp_path, "unknown route 'ring'")
    refused(arena(tmp_path, "baselines=[oracle]"), tmp_path, "unknown baselines")


def test_latency_delays_each_costmap_by_simulated_time() -> None:
    """With drive.latency_s the planner first sees a frame's costmap that much later."""

    class Recording(McpPlanner):
        def __init__(self) -> None:
            super().__init__()
            self.calls: list[float] = []

        def plan(self, costmap: Any, start_xy: Any, goal_xy: Any) -> Any:
            self.calls.append(episode.sim.time_s)
            return super().plan(costmap, start_xy, goal_xy)

    timings = {}
    for latency in (0.0, 1.5):
        s = setup(route_m=8.0)
        s.drive.latency_s = latency
        s.drive.max_time_s = 6.0
        planner = Recording()
        episode = Episode(s, ConstantPerception("constant", GridSpec(), (32, 32)), planner)
        episode.run()
        timings[latency] = planner.calls[0]
    assert timings[0.0] == pytest.approx(0.0, abs=0.02)  # the first frame, at once
    assert timings[1.5] == pytest.approx(1.5, abs=0.02)  # the first frame, 1.5 s later
