"""Headless drives of the demonstrator (no rendering), one JSON line each: safety and progress.

    .venv/bin/python scripts/sim_sweep.py arid:1 arid:2 forest:1 meadow:4 [--duration 600]
        [--detours-per-minute 3] [--world '{"relief_wavelength_m": 20}']
        [--driver '{"clearance_m": 0.4}']

Per drive: non-traversable contacts (``violations``), obstacle contacts (``collisions``), the
distance driven and its share over ground other than the trail's material (under the base
link: a rough stand-in for the audit's off-trail share of the 2 s corridor), the longest
stretch standing still, the detours driven and tried, the manoeuvres out of a place where the
guard made the robot stand (``recoveries``), the commands the footprint guard changed
(``guarded``; ``held_guarded`` while it held the robot), the terrain's slope, a hash of every odometry pose (two drivers that
drive alike give the same), the wall time. Run from an older checkout (or with its
``plugins/sim`` first on PYTHONPATH) it drives that checkout's driver.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time

import numpy as np
from flint_sim.config import DriverConfig, load_biome
from flint_sim.simulation import OdomSample, Simulation


def drive(
    biome: str, seed: int, duration: float, driver: DriverConfig, world: dict[str, object]
) -> dict[str, object]:
    start = time.time()
    with Simulation(load_biome(biome, world), seed, driver=driver) as sim:
        trail = set(sim.layout.trail.material.tolist())
        dist, off, prev, still_since, longest = 0.0, 0.0, None, None, 0.0
        poses = hashlib.sha256()
        for sample in sim.run(duration, render=False):
            if not isinstance(sample, OdomSample):
                continue
            poses.update(np.ascontiguousarray(sample.T_odom_base).tobytes())
            xy = sample.T_odom_base[:2, 3].copy()
            if prev is not None:
                step = float(np.linalg.norm(xy - prev))
                dist += step
                off += step * (int(sim.layout.material_at(xy)) not in trail)
            prev = xy
            if abs(sample.linear[0]) < 0.05:
                still_since = sim.time_s if still_since is None else still_since
                longest = max(longest, sim.time_s - still_since)
            else:
                still_since = None
        return {
            "biome": biome,
            "seed": seed,
            "duration_s": duration,
            "violations": sim.violations,
            "collisions": sim.collisions,
            "distance_m": round(dist, 1),
            "off_trail_share": round(off / max(dist, 1e-9), 3),
            "longest_still_s": round(longest, 1),
            "detours": sim.driver.detours,
            "detour_tries": getattr(sim.driver, "detour_tries", None),  # None: an older driver
            "recoveries": getattr(sim.driver, "recoveries", None),
            "guarded": getattr(sim.driver, "guarded", None),  # commands the guard changed
            "held_guarded": getattr(sim.driver, "held_guarded", None),
            "slope_deg_median_p95": _slopes(sim.layout.heights, sim.layout.size_m),
            "odometry_sha256": poses.hexdigest()[:16],
            "wall_s": round(time.time() - start, 1),
        }


def _slopes(heights: np.ndarray, size_m: float) -> list[float]:
    """The terrain's slope in degrees: median and 95th percentile over the heightfield."""
    gy, gx = np.gradient(heights, size_m / (heights.shape[0] - 1))
    slope = np.degrees(np.arctan(np.hypot(gx, gy)))
    return [round(float(np.median(slope)), 1), round(float(np.percentile(slope, 95)), 1)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("drives", nargs="+", help="biome:seed")
    parser.add_argument("--duration", type=float, default=600.0)
    parser.add_argument(
        "--detours-per-minute", type=float, default=None, help="the driver's (default: its own)"
    )
    parser.add_argument(
        "--world", type=json.loads, default={}, help="world overrides as JSON (default: none)"
    )
    parser.add_argument(
        "--driver", type=json.loads, default={}, help="driver overrides as JSON (default: none)"
    )
    args = parser.parse_args()
    driver = DriverConfig(**args.driver)
    if args.detours_per_minute is not None:
        driver.detours_per_minute = args.detours_per_minute
    for spec in args.drives:
        biome, seed = spec.split(":")
        print(json.dumps(drive(biome, int(seed), args.duration, driver, args.world)), flush=True)


if __name__ == "__main__":
    main()
