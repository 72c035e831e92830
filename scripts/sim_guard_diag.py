"""Where and why the demonstrator's footprint guard steps in, one JSON line per headless drive.

    .venv/bin/python scripts/sim_guard_diag.py forest:1 forest:2 [--duration 300]
        [--world '{"relief_wavelength_m": 20, "relief_range_m": [0.8, 1.3]}']

Per drive: the robot's slip against the unicycle the driver's rollouts assume (body-frame
sideways speed, forward speed and yaw rate against the command, while moving faster than
0.3 m/s; and where a 0.8 s rollout of the command ends against where the robot was 0.8 s later),
the share of control ticks on a detour and in a recovery manoeuvre, the guard's changed
commands split into those on a detour and on the trail, for those on the trail which clearance
was the smaller (ground or obstacles) and its median, and the share of the distance driven over
ground other than the trail's material. It wraps the driver's methods to watch them; it changes
no command.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from flint_sim import demonstrator as dm
from flint_sim.config import DriverConfig, load_biome
from flint_sim.simulation import Simulation

MOVING_MPS = 0.3
ROLLOUT_S = 0.8


def _pct(values: np.ndarray, qs: tuple[int, ...] = (50, 90, 99)) -> list[float]:
    return [round(float(v), 3) for v in np.percentile(values, qs)] if len(values) else []


def drive(biome: str, seed: int, duration: float, world: dict[str, object]) -> dict[str, object]:
    ticks: list[tuple[np.ndarray, float, float, float, bool, bool, int]] = []
    trail_clearance: list[np.ndarray] = []
    command = dm.Demonstrator.command

    def watched(self: dm.Demonstrator, T: np.ndarray) -> dm.Command:
        guarded, manoeuvre = self.guarded, self.manoeuvre is not None
        cmd = command(self, T)
        xy, yaw = T[:2, 3].copy(), dm._yaw(T)
        changed = self.guarded - guarded
        if changed and self.path is None:
            trail_clearance.append(self._clearance_at(xy, yaw))
        ticks.append((xy, yaw, cmd.v, cmd.omega, self.path is not None, manoeuvre, changed))
        return cmd

    dm.Demonstrator.command = watched  # type: ignore[method-assign]
    try:
        with Simulation(load_biome(biome, world), seed, driver=DriverConfig()) as sim:
            for _ in sim.run(duration, render=False):
                pass
            dt, layout = sim.driver.dt, sim.layout
    finally:
        dm.Demonstrator.command = command  # type: ignore[method-assign]
    xy = np.array([t[0] for t in ticks])
    yaw = np.unwrap([t[1] for t in ticks])
    v, omega = np.array([t[2] for t in ticks]), np.array([t[3] for t in ticks])
    detour = np.array([t[4] for t in ticks])
    manoeuvre = np.array([t[5] for t in ticks])
    changed = np.array([t[6] for t in ticks])
    velocity = np.diff(xy, axis=0) / dt
    c, s = np.cos(yaw[:-1]), np.sin(yaw[:-1])
    forward = c * velocity[:, 0] + s * velocity[:, 1]
    sideways = c * velocity[:, 1] - s * velocity[:, 0]
    moving = v[:-1] > MOVING_MPS
    k = round(ROLLOUT_S / dt)
    ends = []
    for i in np.flatnonzero(v[:-k] > MOVING_MPS):
        poses, _ = dm.rollout(xy[i], float(yaw[i]), dm.Command(v[i], omega[i]), ROLLOUT_S)
        ends.append(float(np.linalg.norm(poses[-1] - xy[i + k])))
    trail = set(layout.trail.material.tolist())
    step = np.r_[0.0, np.linalg.norm(np.diff(xy, axis=0), axis=1)]
    off = np.array([int(layout.material_at(p)) not in trail for p in xy])
    gc = np.array(trail_clearance).reshape(-1, 2)
    return {
        "biome": biome,
        "seed": seed,
        "world": world,
        "duration_s": duration,
        "sideways_mps_p50_p90_p99": _pct(np.abs(sideways[moving])),
        "forward_error_mps_p50_p90": _pct(np.abs(forward[moving] - v[:-1][moving]), (50, 90)),
        "yaw_rate_error_p50_p90": _pct(
            np.abs(np.diff(yaw)[moving] / dt - omega[:-1][moving]), (50, 90)
        ),
        "rollout_end_error_m_p50_p90_p99": _pct(np.array(ends)),
        "detour_tick_share": round(float(detour.mean()), 3),
        "manoeuvre_tick_share": round(float(manoeuvre.mean()), 3),
        "guarded_on_detour": int(changed[detour].sum()),
        "guarded_on_trail": int(changed[~detour].sum()),
        "on_trail_ground_closer": int((gc[:, 0] < gc[:, 1]).sum()),
        "on_trail_ground_clearance_median_m": round(float(np.median(gc[:, 0])), 3)
        if len(gc)
        else None,
        "off_trail_share": round(float((step * off).sum() / max(step.sum(), 1e-9)), 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("drives", nargs="+", help="biome:seed")
    parser.add_argument("--duration", type=float, default=300.0)
    parser.add_argument(
        "--world", type=json.loads, default={}, help="world overrides as JSON (default: none)"
    )
    args = parser.parse_args()
    for spec in args.drives:
        biome, seed = spec.split(":")
        print(json.dumps(drive(biome, int(seed), args.duration, args.world)), flush=True)


if __name__ == "__main__":
    main()
