"""``flint sim audit``: what logs teach, read back from real recordings of two biomes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from flint.config import compose_config
from flint.core.errors import ConfigError
from flint.core.registry import Registry
from flint_sim.audit import AuditConfig, run_audit
from flint_sim.commands import SimAudit
from flint_sim.config import CameraConfig, DriverConfig, RecordConfig
from flint_sim.recorder import record


@pytest.fixture(scope="module")
def two_biomes(tmp_path_factory, world_factory) -> list[str]:
    paths = []
    for biome in ("forest", "arid"):
        cfg = RecordConfig(
            out=str(tmp_path_factory.mktemp("audit") / biome),
            seed=2,
            duration=6.0,
            world=world_factory(biome),
            camera=CameraConfig(width=128, height=68),
            driver=DriverConfig(stops_per_minute=0.0),
        )
        record(cfg)
        paths.append(cfg.out)
    return paths


def test_report_has_corridor_shares_and_held_out_baselines(two_biomes) -> None:
    report = run_audit(AuditConfig(logs=two_biomes, every=2, progress=False))
    for path, log in report["logs"].items():
        assert log["corridor_frames"] > 0, path
        assert sum(log["corridor_share"].values()) == pytest.approx(1.0)
        assert log["non_traversable_ground_under_corridor"] == 0.0  # the demonstrator is safe
        assert 0 <= log["off_trail_share"] <= 1
        assert 0 <= log["hazard_pixels_in_view"] <= 1
    assert set(report["baselines"]) == {"forest", "arid"}
    for row in report["baselines"].values():
        for key in ("row_only_auroc", "prior_map_auroc", "row_only_nontrav_auprc"):
            assert 0 <= row[key] <= 1


def test_the_prior_maps_auroc_splits_by_class(two_biomes) -> None:
    """Per class of a held-out biome: its share and how well the prior map ranks it against
    the other side; either side's classes, weighted by share, give back the overall AUROC."""
    from flint_sim.ontology import CLASSES, TRAVERSABLE

    report = run_audit(AuditConfig(logs=two_biomes, every=2, progress=False))
    trav = {c.name for c in CLASSES if c.traversable == TRAVERSABLE}
    for row in report["baselines"].values():
        split = row["prior_map_by_class"]
        assert sum(c["share"] for c in split.values()) == pytest.approx(1.0)
        assert all(0 <= c["mean_row"] <= 1 for c in split.values())
        for side in (trav, set(split) - trav):
            mine = {k: v for k, v in split.items() if k in side}
            total = sum(v["share"] for v in mine.values())
            mean = sum(v["share"] * v["auroc_vs_other_side"] for v in mine.values()) / total
            assert mean == pytest.approx(row["prior_map_auroc"], abs=1e-9)


def test_one_biome_has_no_baselines(two_biomes) -> None:
    report = run_audit(AuditConfig(logs=two_biomes[:1], every=3, progress=False))
    assert report["baselines"] == {}


def test_command_prints_and_writes_json(two_biomes, tmp_path: Path, capsys) -> None:
    reg = Registry.load()
    out = tmp_path / "audit.json"
    logs = ",".join(two_biomes)
    cfg = compose_config(
        reg, "sim_audit", [f"logs=[{logs}]", "every=3", f"out={out}", "progress=false"]
    )
    assert SimAudit(registry=reg).run(cfg) == 0
    printed = capsys.readouterr().out
    assert "held-out biome" in printed and "off-trail" in printed
    assert set(json.loads(out.read_text())["logs"]) == set(two_biomes)


def test_no_logs_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="needs logs"):
        run_audit(AuditConfig(logs=[]))
