"""Top-down pictures of arena runs: the world's ground truth, the route, where each head drove
and where the operator took over (like the paper's trajectory figure)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from flint_sim.arena.episode import EpisodeResult


def plot_runs(results: Sequence[EpisodeResult], path: Path) -> Path:
    """One panel per run, side by side: trajectory by stretch, interventions marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(results)
    cols = min(n, 3)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 5.0 * rows), squeeze=False)
    for ax, res in zip(axes.flat, results, strict=False):
        rgb, extent = res.background
        ax.imshow(rgb, extent=extent, origin="lower", interpolation="nearest")
        route = res.route.waypoints
        ax.plot(route[:, 0], route[:, 1], "--", color="white", lw=1.2, label="route")
        ax.plot(route[0, 0], route[0, 1], "o", color="white", ms=6)
        for k in np.unique(res.track[:, 3]) if len(res.track) else []:
            seg = res.track[res.track[:, 3] == k]
            ax.plot(seg[:, 1], seg[:, 2], "-", color="#1f5fff", lw=1.6)
        major = [i for i in res.interventions if i.major]
        minor = [i for i in res.interventions if not i.major]
        if major:
            ax.plot(
                [i.x for i in major],
                [i.y for i in major],
                "X",
                color="red",
                ms=10,
                mec="black",
                label=f"major ({len(major)})",
            )
        if minor:
            ax.plot(
                [i.x for i in minor],
                [i.y for i in minor],
                "o",
                color="orange",
                ms=8,
                mec="black",
                label=f"minor ({len(minor)})",
            )
        done = "completed" if res.completed else f"stopped at {res.progress_m:.0f} m"
        ax.set_title(f"{res.head} ({res.role}), seed {res.seed}: {done}", fontsize=10)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
        ax.set_aspect("equal")
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.suptitle("arena: driven trajectories (blue), route (dashed), interventions", fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
