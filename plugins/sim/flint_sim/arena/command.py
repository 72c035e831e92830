"""``flint arena``: closed-loop runs of trained heads (and the two bounds) on one world and route.

Everything is checked before anything drives: every head against the backbone, the planner's
options, the route inside the world and drivable for every seed. Then each head drives each
seed in turn on identical worlds; ``<out>/arena.json`` holds the metrics per run and per head,
``<out>/trajectories_seed<n>.png`` the top-down picture of every head's drive.
"""

from __future__ import annotations

import json
import os
import platform
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from tqdm import tqdm

from flint.assemble import apply_process_options, top_level_options
from flint.core.command import Command
from flint.core.errors import ConfigError
from flint.core.heads import resolve_precision
from flint.executor import Task, build_executor
from flint.io.outputs import check_writable
from flint_sim.arena.config import (
    ROUTES,
    DriveConfig,
    DrivenCost,
    InterventionRules,
)
from flint_sim.config import CameraConfig, PhysicsConfig, WorldConfig

GROUND_TRUTH, CONSTANT = "ground_truth", "constant"


def _arena_camera() -> CameraConfig:
    return CameraConfig(rate_hz=2.0)


@dataclass
class ArenaOptions:
    """The options of ``flint arena`` (the groups world, backbone, costmap, planner and head are
    configured in their own nodes)."""

    heads: list[str] = field(default_factory=list)
    """Trained heads: names ($FLINT_HEADS/<name>.safetensors) or checkpoint paths; heads added
    with +head=<name> run too."""
    baselines: list[str] = field(default_factory=lambda: [GROUND_TRUTH, CONSTANT])
    """The bounds driven beside the heads: ground_truth (a perfect costmap of what the camera
    sees) and constant (cost 50 everywhere in view); [] for none."""
    seed: int = 0
    """World seed (the same world, trail and obstacles for every head)."""
    seeds: list[int] = field(default_factory=list)
    """Several world seeds (replaces ``seed``); a head's metrics add up over them."""
    route: str = "trail"
    """trail: along the world's trail loop from the start (laps when longer than the loop);
    waypoints: the points in ``waypoints``."""
    route_m: float = 200.0
    """Length of a trail route."""
    waypoint_spacing_m: float = 10.0
    """Distance between a trail route's waypoints (the planner's successive goals)."""
    waypoints: list[Any] = field(default_factory=list)
    """[[x, y], ...] world points for route=waypoints."""
    world: WorldConfig = field(default_factory=WorldConfig)
    camera: CameraConfig = field(default_factory=_arena_camera)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    drive: DriveConfig = field(default_factory=DriveConfig)
    rules: InterventionRules = field(default_factory=InterventionRules)
    driven_cost: DrivenCost = field(default_factory=DrivenCost)
    head_precision: str = "auto"
    """Precision of the fused MLP heads (see flint run --help)."""
    out: str = "runs/arena"
    """Output folder: arena.json and the trajectory pictures."""
    threads: int = 1
    """torch intra-op threads. Fixed (not 0 = auto) so identical inputs give identical metrics."""
    progress: bool = True
    """Show a progress bar per run."""
    log_level: str = "WARNING"
    """Python logging level."""


class ArenaCommand(Command):
    """Drive each head (and the bounds) along a route in a simulated world; count interventions."""

    name: ClassVar[str] = "arena"
    help: ClassVar[str] = (
        "closed loop: flint arena heads=[stego,traj] world=forest route=trail route_m=200 seed=0"
    )
    config_name: ClassVar[str | None] = "arena"
    options: ClassVar[type | None] = ArenaOptions

    def run(self, cfg: Any) -> int:
        from flint.evaluate.tasks import plain_config
        from flint_sim.arena.episode import prepare_world
        from flint_sim.arena.figures import plot_runs
        from flint_sim.arena.metrics import KEYS, head_metrics, table
        from flint_sim.arena.tasks import ArenaWork, build_live, load_run, run_done, run_path

        opts: ArenaOptions = top_level_options(ArenaOptions, cfg)
        resolve_precision(opts.head_precision)
        if opts.route not in ROUTES:
            raise ConfigError(f"unknown route {opts.route!r}: choose one of {', '.join(ROUTES)}")
        out = check_writable(opts.out, "out")
        apply_process_options(opts.log_level, opts.threads)
        executor = build_executor(cfg.get("executor"), progress=opts.progress)
        work = ArenaWork(plain_config(cfg), str(out), ArenaOptions, opts.progress)
        work.bars = opts.progress and executor.in_process
        seeds = [int(s) for s in opts.seeds] or [opts.seed]
        with executor:
            # a cluster's workers build their perception while this process builds its own
            executor.prepare(work)
            live = build_live(self.registry, cfg, ArenaOptions)
            for seed in seeds:  # every seed hosts the route, before anything drives
                prepare_world(live.setup(seed))[0].close()
            keys = {f"{n}/seed{s}": (n, s) for s in seeds for n in live.names}
            todo = [
                Task(k, a)
                for k, a in keys.items()
                if not run_done(run_path(out, *a), work.fingerprint(live, *a))
            ]
            if len(todo) < len(keys):
                print(f"arena: {len(keys) - len(todo)} of {len(keys)} runs already done in {out}")
            outcomes = executor.map(work, todo, desc="arena", state=live)
        failed = {k: o.error for k, o in outcomes.items() if not o.ok}
        loaded = {k: load_run(run_path(out, *a)) for k, a in keys.items() if k not in failed}
        runs = [m for m, _ in loaded.values()]
        per_head = {
            name: head_metrics(
                [m for m, r in loaded.values() if r.head == name],
                [x for _, r in loaded.values() if r.head == name for x in r.percentiles],
            )
            for name in live.names
            if any(r.head == name for _, r in loaded.values())
        }
        planner = live.planner
        report = {
            "world": opts.world.name,
            "route": opts.route,
            "route_m": runs[0]["route_m"] if runs else 0.0,
            "seeds": seeds,
            "keys": list(KEYS),
            "heads": per_head,
            "runs": runs,
            "failed": failed,
            "backbone": live.backbone.backbone_id if live.backbone else None,
            "planner": {"name": planner.name, **_config_dict(planner.config)},
            "cpu": _cpu(),
        }
        out.mkdir(parents=True, exist_ok=True)
        (out / "arena.json").write_text(json.dumps(report, indent=2))
        for seed in seeds:
            mine = [r for _, r in loaded.values() if r.seed == seed]
            if mine:
                plot_runs(mine, out / f"trajectories_seed{seed}.png")
        print(table(per_head))
        for r in runs:
            print(_timing(r))
        for key, message in failed.items():
            print(f"FAILED {key}: {message}")
        print(f"CPU: {report['cpu']}, {os.cpu_count()} cores as seen by this process")
        print(f"arena: {out / 'arena.json'}")
        return 1 if failed else 0


@contextmanager
def progress_bar(desc: str, enabled: bool) -> Iterator[Callable[[float, int, float], None]]:
    """A bar of route metres for one run; yields the episode's progress callback."""
    bar = tqdm(
        total=0,
        desc=desc,
        unit="m",
        disable=not enabled,
        bar_format="{desc}: {n:.0f}/{total:.0f} m |{bar}| {elapsed}<{remaining} {postfix}",
    )
    state = {"total": 0.0}

    def advance(route_s: float, interventions: int, route_m: float) -> None:
        if route_m and state["total"] != route_m:
            bar.total = state["total"] = route_m
        step = max(route_s - bar.n, 0.0)
        if step >= 1.0:
            bar.update(step)
            bar.set_postfix_str(f"interventions {interventions}")

    try:
        yield advance
    finally:
        bar.close()


def _timing(run: dict[str, Any]) -> str:
    """How long a run took on this machine, and per kilometre of route."""
    done = run["progress_m"]
    per_km = run["wall_s"] / 60.0 / (done / 1000.0) if done > 0 else float("nan")
    ms = run["perception_ms_median"]
    return (
        f"{run['head']} seed {run['seed']}: {done:.0f} of {run['route_m']:.0f} m in "
        f"{run['wall_s']:.0f} s ({per_km:.1f} min per km), {run['frames']} frames, "
        f"perception median {'-' if ms is None else f'{ms:.1f}'} ms"
    )


def _config_dict(config: Any) -> dict[str, Any]:
    try:
        return asdict(config)
    except TypeError:
        return {}


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()
