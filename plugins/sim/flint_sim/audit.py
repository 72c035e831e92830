"""What a simulated log teaches: ``flint sim audit logs=[...]``.

For every log: which materials lie under the 2 s driven corridor (how much of it is off the
trail, how many traversable materials the wheels meet, whether any of it is non-traversable
ground), and how many hazard pixels are in view. Across logs of several biomes: the difficulty
baselines on each held-out biome, fitted on the others -- a predictor that sees only a pixel's
image row, and a fixed prior map of (row, column) -- scored by AUROC (traversable positive) and
by the AUPRC of the non-traversable class, and the prior map's AUROC split by class (which
classes the layout ranks right without looking). A later head-against-head table means
something only where it clears these baselines. Metrics come from scikit-learn.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flint.core.corridor import driven_corridor
from flint.core.errors import ConfigError, SourceError
from flint.core.robot import RobotGeometry
from flint.io.bag_source import BagSource
from flint.io.tf_tree import SkipFrame
from flint_sim.messages import TOPICS
from flint_sim.ontology import CLASSES, GROUND, IGNORE, NOT_TRAVERSABLE, TRAVERSABLE, C

TRAIL = (C.DIRT_TRAIL, C.DIRT_ROAD)
HAZARD_GROUND = tuple(g for g in GROUND if CLASSES[g].traversable == NOT_TRAVERSABLE)
ROW_BINS = 64
PRIOR_BINS = (32, 32)
MOVING_M = 0.3
"""A frame whose robot moves less than this over the horizon has no corridor (stationary)."""


@dataclass
class AuditConfig:
    """``flint sim audit``: what simulated logs teach, printed and in JSON."""

    logs: list[str] = field(default_factory=list)
    """Logs (rosbag2 directories written by ``flint sim record``) to audit."""
    every: int = 5
    """Audit every n-th camera frame."""
    horizon_s: float = 2.0
    """Length of the driven corridor (the paper's 2 s)."""
    pixels_per_frame: int = 4000
    """Pixels sampled per frame for the baselines."""
    out: str = ""
    """Write the JSON report here ('' = print only)."""
    progress: bool = True
    """Show a progress bar over each log's frames."""
    seed: int = 0
    """Seed of the pixel sampling."""


@dataclass
class LogAudit:
    """One log's corridor and view statistics, and its pixels for the baselines.

    Corridor shares are of the corridor's ground pixels: where the image shows the robot's own
    body, an obstacle or the sky over the corridor, the pixel says nothing about the ground
    (``corridor_not_ground`` is that share)."""

    path: str
    biome: str
    seed: int | None
    frames: int = 0
    corridor_frames: int = 0
    corridor: Counter[int] = field(default_factory=Counter)
    hazard_pixels: int = 0
    ground_pixels: int = 0
    rows: list[np.ndarray] = field(default_factory=list)
    cols: list[np.ndarray] = field(default_factory=list)
    labels: list[np.ndarray] = field(default_factory=list)
    classes: list[np.ndarray] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        ground = {k: v for k, v in self.corridor.items() if k in GROUND}
        total = sum(ground.values()) or 1
        share = {CLASSES[k].name: v / total for k, v in sorted(ground.items())}
        off = sum(v for k, v in ground.items() if k not in TRAIL) / total
        ground_bad = sum(v for k, v in ground.items() if k in HAZARD_GROUND) / total
        materials = [
            CLASSES[k].name
            for k, v in ground.items()
            if CLASSES[k].traversable == TRAVERSABLE and v / total >= 0.01
        ]
        seen = sum(self.corridor.values()) or 1
        return {
            "biome": self.biome,
            "seed": self.seed,
            "frames": self.frames,
            "corridor_frames": self.corridor_frames,
            "corridor_share": share,
            "corridor_not_ground": 1 - total / seen if ground else 1.0,
            "off_trail_share": off,
            "traversable_materials_under_wheels": sorted(materials),
            "non_traversable_ground_under_corridor": ground_bad,
            "hazard_pixels_in_view": self.hazard_pixels / max(self.ground_pixels, 1),
        }


def audit_log(path: str, cfg: AuditConfig, rng: np.random.Generator) -> LogAudit:
    """Read one log's frames (ground truth included) and collect its statistics."""
    gt = {"semantic": TOPICS.semantic, "traversable": TOPICS.traversable}
    source = BagSource(BagSource.Config(path=path, ground_truth_topics=gt, every=cfg.every))
    meta = source.metadata
    if "biome" not in meta:
        raise SourceError(f"{path} has no simulator metadata on {TOPICS.world}: not a sim log")
    geometry = source.robot_geometry or RobotGeometry()
    log = LogAudit(path, str(meta["biome"]), meta.get("seed"))
    for frame in _progress(source.frames(), cfg, Path(path).name):
        log.frames += 1
        _view(log, frame.ground_truth, cfg, rng)
        try:
            future = source.future_poses(frame.stamp_ns, cfg.horizon_s)
        except SkipFrame:
            continue
        if np.linalg.norm(future[-1][:3, 3] - future[0][:3, 3]) < MOVING_M:
            continue
        mask = driven_corridor(
            frame.camera, frame.T_base_camera, frame.T_odom_base, future, geometry
        ).mask
        counts = np.bincount(frame.ground_truth["semantic"][mask], minlength=len(CLASSES))
        log.corridor.update({int(k): int(v) for k, v in enumerate(counts) if v})
        log.corridor_frames += 1
    return log


def _view(
    log: LogAudit, truth: dict[str, np.ndarray], cfg: AuditConfig, rng: np.random.Generator
) -> None:
    semantic, trav = truth["semantic"], truth["traversable"]
    ground = np.isin(semantic, GROUND)
    log.ground_pixels += int(ground.sum())
    log.hazard_pixels += int(np.isin(semantic, HAZARD_GROUND).sum())
    v, u = np.nonzero(trav != IGNORE)
    if len(v) == 0:
        return
    pick = rng.choice(len(v), size=min(cfg.pixels_per_frame, len(v)), replace=False)
    h, w = trav.shape
    log.rows.append(v[pick] / h)
    log.cols.append(u[pick] / w)
    log.labels.append(trav[v[pick], u[pick]] == TRAVERSABLE)
    log.classes.append(semantic[v[pick], u[pick]])


def baselines(logs: list[LogAudit]) -> dict[str, dict[str, float]]:
    """Per held-out biome: row-only and prior-map predictors fitted on the other biomes."""
    from sklearn.metrics import average_precision_score, roc_auc_score

    biomes = sorted({log.biome for log in logs})
    out: dict[str, dict[str, float]] = {}
    for held in biomes:
        train = _pixels([lg for lg in logs if lg.biome != held])
        test = _pixels([lg for lg in logs if lg.biome == held])
        if train is None or test is None or len(set(test[2].tolist())) < 2:
            continue
        scores = {
            "row_only": _fit_bins(train, test, (ROW_BINS,)),
            "prior_map": _fit_bins(train, test, PRIOR_BINS),
        }
        row: dict[str, Any] = {"non_traversable_share": float(1 - test[2].mean())}
        for name, p in scores.items():
            row[f"{name}_auroc"] = float(roc_auc_score(test[2], p))
            row[f"{name}_nontrav_auprc"] = float(average_precision_score(~test[2], 1 - p))
        row["prior_map_by_class"] = _by_class(test, scores["prior_map"])
        out[held] = row
    return out


def _by_class(pixels: Pixels, p: np.ndarray) -> dict[str, dict[str, float]]:
    """Per class of the held-out pixels: its share, mean image row (0 top, 1 bottom), the prior
    map's mean P(traversable) on it, and the AUROC of the class alone against every pixel of
    the other side (near 1: the map ranks it right without looking). The prior map's AUROC is
    the share-weighted mean of these over either side's classes."""
    from sklearn.metrics import roc_auc_score

    rows, _, y, classes = pixels
    out = {}
    for c in np.unique(classes):
        mine = classes == c
        trav = bool(y[mine].all())
        other = ~y if trav else y
        row = {
            "share": float(mine.mean()),
            "mean_row": float(rows[mine].mean()),
            "mean_p_traversable": float(p[mine].mean()),
        }
        if other.any():
            truth = np.r_[np.ones(mine.sum()), np.zeros(other.sum())]
            score = np.r_[p[mine], p[other]] if trav else np.r_[-p[mine], -p[other]]
            row["auroc_vs_other_side"] = float(roc_auc_score(truth, score))
        out[CLASSES[int(c)].name] = row
    return out


Pixels = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""Sampled pixels: image row and column (0..1), traversable, class id."""


def _pixels(logs: list[LogAudit]) -> Pixels | None:
    if not logs or not any(lg.labels for lg in logs):
        return None
    rows = np.concatenate([r for lg in logs for r in lg.rows])
    cols = np.concatenate([c for lg in logs for c in lg.cols])
    labels = np.concatenate([y for lg in logs for y in lg.labels])
    classes = np.concatenate([k for lg in logs for k in lg.classes])
    return rows, cols, labels, classes


def _fit_bins(
    train: Pixels,
    test: Pixels,
    bins: tuple[int, ...],
) -> np.ndarray:
    """P(traversable) per (row[, column]) bin of the training pixels, read at the test pixels
    (a Laplace-smoothed frequency; bins without training pixels get the overall rate)."""

    def index(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        r = np.minimum((rows * bins[0]).astype(int), bins[0] - 1)
        if len(bins) == 1:
            return r
        c = np.minimum((cols * bins[1]).astype(int), bins[1] - 1)
        return r * bins[1] + c

    size = int(np.prod(bins))
    idx = index(train[0], train[1])
    pos = np.bincount(idx, weights=train[2].astype(float), minlength=size)
    n = np.bincount(idx, minlength=size)
    rate = float(train[2].mean())
    p = (pos + rate) / (n + 1.0)
    return p[index(test[0], test[1])]


def run_audit(cfg: AuditConfig) -> dict[str, Any]:
    """Audit every log and fit the baselines; the JSON-ready report."""
    if not cfg.logs:
        raise ConfigError("sim audit needs logs: logs=[runs/forest_1,runs/meadow_1,...]")
    if cfg.every < 1 or cfg.horizon_s <= 0 or cfg.pixels_per_frame < 1:
        raise ConfigError("sim audit needs every >= 1, horizon_s > 0 and pixels_per_frame >= 1")
    rng = np.random.default_rng(cfg.seed)
    logs = [audit_log(path, cfg, rng) for path in cfg.logs]
    return {
        "logs": {lg.path: lg.summary() for lg in logs},
        "baselines": baselines(logs),
        "targets": TARGETS,
    }


TARGETS = {
    "off_trail_share": ">= 0.25",
    "traversable_materials_under_wheels": ">= 3",
    "non_traversable_ground_under_corridor": "0",
    "row_only_auroc": "<= 0.80 on a held-out biome",
    "prior_map_auroc": "<= 0.80 on a held-out biome",
}


def format_report(report: dict[str, Any]) -> str:
    """The report as tables: one row per log, one per held-out biome."""
    from flint.core.timing import format_table

    rows = [
        [
            Path(path).name,
            s["biome"],
            str(s["corridor_frames"]),
            f"{s['off_trail_share']:.2f}",
            str(len(s["traversable_materials_under_wheels"])),
            f"{s['non_traversable_ground_under_corridor']:.4f}",
            f"{s['hazard_pixels_in_view']:.3f}",
        ]
        for path, s in report["logs"].items()
    ]
    heads = [
        "log",
        "biome",
        "corridor frames",
        "off-trail",
        "trav. materials",
        "non-trav ground",
        "hazard px",
    ]
    text = format_table(rows, heads)
    base = [
        [
            biome,
            f"{b['row_only_auroc']:.3f}",
            f"{b['prior_map_auroc']:.3f}",
            f"{b['row_only_nontrav_auprc']:.3f}",
            f"{b['prior_map_nontrav_auprc']:.3f}",
            f"{b['non_traversable_share']:.3f}",
        ]
        for biome, b in report["baselines"].items()
    ]
    if base:
        heads = [
            "held-out biome",
            "row-only AUROC",
            "prior-map AUROC",
            "row-only AUPRC(non)",
            "prior-map AUPRC(non)",
            "non-trav share",
        ]
        text += "\n\n" + format_table(base, heads)
    else:
        text += "\n\nbaselines: need logs of at least two biomes"
    return text


def _progress(frames: Any, cfg: AuditConfig, name: str) -> Any:
    from tqdm import tqdm

    return tqdm(frames, desc=f"audit {name}", unit="frame", disable=not cfg.progress)
