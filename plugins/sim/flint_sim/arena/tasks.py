"""The arena's tasks: one per head x world x seed, on any executor (``executor=local|ray``).

The command's composed config travels as plain data (:class:`ArenaWork`); each process that
runs tasks builds the registry, the backbone, the heads and the planner from it once
(:class:`ArenaLive`). A task drives one head through one seed's world and writes its run
atomically to ``<out>/runs/<head>_seed<n>.safetensors`` (track, interventions, metrics, the
top-down map) under a fingerprint of everything it depends on, so a restarted command skips
the runs that are done and a killed worker leaves nothing half-written.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from flint.assemble import build_config_for, build_group, build_plugin, top_level_options
from flint.core.errors import ConfigError
from flint.core.interfaces import Backbone, Head, Planner
from flint.core.ipm import GridSpec
from flint.core.pipeline import check_heads
from flint.core.registry import Registry
from flint.evaluate.heads import head_path, load_heads
from flint.executor import Work
from flint.label.store import fingerprint, read_metadata, read_tensors, write_atomic
from flint_sim.arena.config import RouteConfig
from flint_sim.arena.episode import Episode, EpisodeResult, EpisodeSetup
from flint_sim.arena.interventions import Intervention
from flint_sim.arena.metrics import run_metrics
from flint_sim.arena.perception import (
    BOUNDS,
    GROUND_TRUTH,
    ConstantPerception,
    GroundTruthPerception,
    HeadPerception,
    Perception,
)
from flint_sim.arena.route import Route

FORMAT = "flint-arena-run/1"
BOUND_GRID = (32, 32)
"""Patch grid of the bounds when no head (and so no backbone) runs: DINOv3's at 512 px."""
UNTIMED = ("wall_s", "perception_ms_median")
"""Run metrics that measure the machine, not the drive."""


@dataclass
class ArenaLive:
    """What arena tasks work with, built from the config once per process."""

    opts: Any
    grid: GridSpec
    backbone: Backbone | None
    heads: dict[str, Head]
    head_digests: dict[str, str]
    """sha256 of each head's checkpoint file (a retrained head is a new run)."""
    planner: Planner

    @property
    def names(self) -> list[str]:
        """Every perception driven: the heads in order, then the bounds."""
        return [*self.heads, *self.opts.baselines]

    def perception(self, name: str) -> Perception:
        if name in self.heads:
            assert self.backbone is not None
            head = self.heads[name]
            return HeadPerception(name, self.backbone, head, self.grid, self.opts.head_precision)
        shape = self.backbone.grid_shape if self.backbone is not None else BOUND_GRID
        cls = GroundTruthPerception if name == GROUND_TRUTH else ConstantPerception
        return cls(name, self.grid, shape)

    def setup(self, seed: int) -> EpisodeSetup:
        o = self.opts
        route = RouteConfig(o.route, o.route_m, o.waypoint_spacing_m, points(o.waypoints))
        lethal = int(getattr(self.planner.config, "lethal", 65))
        return EpisodeSetup(
            o.world, seed, route, o.camera, o.physics, o.drive, o.rules, o.driven_cost, lethal
        )


def build_live(registry: Registry, cfg: DictConfig, options: type) -> ArenaLive:
    """Everything checked that can be before a world is built: options, heads, planner."""
    opts = top_level_options(options, cfg)
    grid = build_config_for(GridSpec, cfg.costmap)
    if grid.frame != "odom":
        raise ConfigError("flint arena fuses odom costmaps: leave costmap.frame=odom")
    unknown = sorted(set(opts.baselines) - set(BOUNDS))
    if unknown:
        raise ConfigError(
            f"unknown baselines {unknown}: choose from {sorted(BOUNDS)} (or baselines=[])"
        )
    heads: dict[str, Head] = dict(build_group(registry, "head", cfg))
    files = {k: Path(str(v.checkpoint)) for k, v in (cfg.get("head") or {}).items()}
    backbone: Backbone | None = None
    if opts.heads or heads:
        backbone = build_plugin(registry, "backbone", cfg.backbone)
        named = load_heads(list(opts.heads), backbone) if opts.heads else {}
        heads.update(named)
        files.update({n: head_path(p) for n, p in zip(named, opts.heads, strict=True)})
        check_heads(backbone, heads)
    clash = sorted(set(heads) & set(opts.baselines))
    if clash:
        raise ConfigError(f"heads named like a baseline: {clash}; rename the checkpoint files")
    if not heads and not opts.baselines:
        raise ConfigError("nothing to drive: pass heads=[<name or checkpoint>,...]")
    digests = {n: _digest(files[n]) if n in files else "" for n in heads}
    planner = build_plugin(registry, "planner", cfg.planner)
    return ArenaLive(opts, grid, backbone, heads, digests, planner)


def points(waypoints: list[Any]) -> list[list[float]]:
    try:
        return [[float(x), float(y)] for x, y in waypoints]
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"waypoints must be [[x, y], ...] in metres, got {waypoints!r}") from exc


def _digest(path: Path) -> str:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return ""


@dataclass
class ArenaWork(Work):
    """The arena's composed config as plain data, and where runs are written."""

    cfg: dict[str, Any]
    out: str
    options: type
    bars: bool = False
    """Per-run progress bars (only where tasks run in the command's process)."""

    def setup(self) -> ArenaLive:
        return build_live(Registry.load(), OmegaConf.create(self.cfg), self.options)

    def fingerprint(self, live: ArenaLive, name: str, seed: int) -> str:
        """What one run depends on: the config (less where it runs and what it prints), the
        head's weights and the seed."""
        cfg = {k: v for k, v in self.cfg.items() if k not in _NOT_RESULTS}
        for key in ("heads", "seed", "seeds"):
            cfg.pop(key, None)
        return fingerprint(FORMAT, cfg, name, live.head_digests.get(name, ""), seed)

    def run(self, live: ArenaLive, args: tuple[str, int]) -> str:
        name, seed = args
        from flint_sim.arena.command import progress_bar

        with progress_bar(f"{name} seed {seed}", self.bars) as advance:
            result = Episode(live.setup(seed), live.perception(name), live.planner, advance).run()
        path = run_path(Path(self.out), name, seed)
        save_run(path, result, self.fingerprint(live, name, seed))
        return str(path)


_NOT_RESULTS = ("executor", "out", "progress", "log_level")


def run_path(out: Path, name: str, seed: int) -> Path:
    return out / "runs" / f"{name}_seed{seed}.safetensors"


def run_done(path: Path, fp: str) -> bool:
    meta = read_metadata(path)
    return meta is not None and meta.get("fingerprint") == fp


def save_run(path: Path, result: EpisodeResult, fp: str) -> None:
    """One run, atomically: arrays as tensors, metrics and interventions as JSON metadata."""
    rgb, extent = result.background
    tensors = {
        "track": torch.from_numpy(np.ascontiguousarray(result.track, dtype=np.float64)),
        "route": torch.from_numpy(np.ascontiguousarray(result.route.waypoints)),
        "percentiles": torch.tensor(result.percentiles, dtype=torch.float64),
        "background": torch.from_numpy(np.ascontiguousarray((rgb * 255).round().astype(np.uint8))),
    }
    meta = {
        "fingerprint": fp,
        "metrics": json.dumps(run_metrics(result)),
        "extent": json.dumps(extent),
        "route_name": result.route.name,
    }
    write_atomic(path, tensors, meta)


def load_run(path: Path) -> tuple[dict[str, Any], EpisodeResult]:
    """(metrics, the run as the figures need it) from a saved run."""
    tensors, meta = read_tensors(path)
    metrics = json.loads(meta["metrics"])
    route = Route(str(meta["route_name"]), tensors["route"].numpy())
    result = EpisodeResult(
        head=metrics["head"],
        role=metrics["role"],
        seed=int(metrics["seed"]),
        route=route,
        track=tensors["track"].numpy(),
        interventions=[Intervention(**i) for i in metrics["interventions_at"]],
        completed=bool(metrics["completed"]),
        progress_m=float(metrics["progress_m"]),
        auto_s=float(metrics["autonomous_s"]),
        frames=int(metrics["frames"]),
        perception_ms=[],
        percentiles=tensors["percentiles"].tolist(),
        wall_s=float(metrics["wall_s"]),
        manual_s=float(metrics["manual_s"]),
        background=(tensors["background"].numpy() / 255.0, json.loads(meta["extent"])),
    )
    return metrics, result
