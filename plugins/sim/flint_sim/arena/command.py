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
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from tqdm import tqdm

from flint.assemble import (
    apply_process_options,
    build_config_for,
    build_group,
    build_plugin,
    top_level_options,
)
from flint.core.command import Command
from flint.core.errors import ConfigError
from flint.core.heads import resolve_precision
from flint.core.interfaces import Backbone, Head
from flint.core.ipm import GridSpec
from flint.core.pipeline import check_heads
from flint.io.outputs import check_writable
from flint_sim.arena.config import (
    ROUTES,
    DriveConfig,
    DrivenCost,
    InterventionRules,
    RouteConfig,
)
from flint_sim.config import CameraConfig, PhysicsConfig, WorldConfig

GROUND_TRUTH, CONSTANT = "ground_truth", "constant"
BOUND_GRID = (32, 32)
"""Patch grid of the bounds when no head (and so no backbone) runs: DINOv3's at 512 px."""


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
        from flint_sim.arena.episode import prepare_world
        from flint_sim.arena.figures import plot_runs
        from flint_sim.arena.metrics import KEYS, head_metrics, run_metrics, table

        opts: ArenaOptions = top_level_options(ArenaOptions, cfg)
        resolve_precision(opts.head_precision)
        out = check_writable(opts.out, "out")
        apply_process_options(opts.log_level, opts.threads)
        perceptions, backbone = self._perceptions(cfg, opts)
        planner = build_plugin(self.registry, "planner", cfg.planner)
        setups = [
            _setup(opts, seed, int(getattr(planner.config, "lethal", 65))) for seed in _seeds(opts)
        ]
        for setup in setups:  # every seed hosts the route, before anything drives
            prepare_world(setup)[0].close()
        runs, results = [], []
        for setup in setups:
            for perception in perceptions:
                result = _drive(setup, perception, planner, opts.progress)
                results.append(result)
                runs.append(run_metrics(result))
        per_head = {
            p.name: head_metrics(
                [r for r in runs if r["head"] == p.name],
                [x for res in results if res.head == p.name for x in res.percentiles],
            )
            for p in perceptions
        }
        report = {
            "world": opts.world.name,
            "route": opts.route,
            "route_m": runs[0]["route_m"] if runs else 0.0,
            "seeds": [s.seed for s in setups],
            "keys": list(KEYS),
            "heads": per_head,
            "runs": runs,
            "backbone": backbone.backbone_id if backbone else None,
            "planner": {"name": planner.name, **_config_dict(planner.config)},
            "cpu": _cpu(),
        }
        out.mkdir(parents=True, exist_ok=True)
        (out / "arena.json").write_text(json.dumps(report, indent=2))
        for setup in setups:
            mine = [r for r in results if r.seed == setup.seed]
            plot_runs(mine, out / f"trajectories_seed{setup.seed}.png")
        print(table(per_head))
        for r in runs:
            print(_timing(r))
        print(f"CPU: {report['cpu']}, {os.cpu_count()} cores as seen by this process")
        print(f"arena: {out / 'arena.json'}")
        return 0

    def _perceptions(self, cfg: Any, opts: ArenaOptions) -> tuple[list[Any], Backbone | None]:
        from flint_sim.arena.perception import (
            BOUNDS,
            ConstantPerception,
            GroundTruthPerception,
            HeadPerception,
            Perception,
        )

        grid = build_config_for(GridSpec, cfg.costmap)
        if grid.frame != "odom":
            raise ConfigError("flint arena fuses odom costmaps: leave costmap.frame=odom")
        unknown = sorted(set(opts.baselines) - set(BOUNDS))
        if unknown:
            raise ConfigError(
                f"unknown baselines {unknown}: choose from {sorted(BOUNDS)} (or baselines=[])"
            )
        heads: dict[str, Head] = dict(build_group(self.registry, "head", cfg))
        backbone: Backbone | None = None
        if opts.heads or heads:
            backbone = build_plugin(self.registry, "backbone", cfg.backbone)
            from flint.plugins.commands.evaluate import load_heads

            heads.update(load_heads(list(opts.heads), backbone) if opts.heads else {})
            check_heads(backbone, heads)
        if not heads and not opts.baselines:
            raise ConfigError("nothing to drive: pass heads=[<name or checkpoint>,...]")
        perceptions: list[Perception] = [
            HeadPerception(n, backbone, h, grid, opts.head_precision)  # type: ignore[arg-type]
            for n, h in heads.items()
        ]
        shape = backbone.grid_shape if backbone is not None else BOUND_GRID
        for name in opts.baselines:
            cls = GroundTruthPerception if name == GROUND_TRUTH else ConstantPerception
            perceptions.append(cls(name, grid, shape))
        return perceptions, backbone


def _seeds(opts: ArenaOptions) -> list[int]:
    return [int(s) for s in opts.seeds] or [opts.seed]


def _setup(opts: ArenaOptions, seed: int, lethal: int) -> Any:
    from flint_sim.arena.episode import EpisodeSetup

    if opts.route not in ROUTES:
        raise ConfigError(f"unknown route {opts.route!r}: choose one of {', '.join(ROUTES)}")
    route = RouteConfig(opts.route, opts.route_m, opts.waypoint_spacing_m, _points(opts.waypoints))
    return EpisodeSetup(
        opts.world,
        seed,
        route,
        opts.camera,
        opts.physics,
        opts.drive,
        opts.rules,
        opts.driven_cost,
        lethal,
    )


def _points(waypoints: list[Any]) -> list[list[float]]:
    try:
        points = [[float(x), float(y)] for x, y in waypoints]
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"waypoints must be [[x, y], ...] in metres, got {waypoints!r}") from exc
    return points


def _drive(setup: Any, perception: Any, planner: Any, progress: bool) -> Any:
    from flint_sim.arena.episode import Episode

    bar = tqdm(
        total=0,
        desc=f"{perception.name} seed {setup.seed}",
        unit="m",
        disable=not progress,
        bar_format="{desc}: {n:.0f}/{total:.0f} m |{bar}| {elapsed}<{remaining} {postfix}",
    )

    def advance(route_s: float, interventions: int) -> None:
        if bar.total != episode.route_length:
            bar.total = episode.route_length
        step = max(route_s - bar.n, 0.0)
        if step >= 1.0:
            bar.update(step)
            bar.set_postfix_str(f"interventions {interventions}")

    episode = Episode(setup, perception, planner, advance)
    try:
        return episode.run()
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
