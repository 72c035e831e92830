"""Commands compose from the packaged Hydra configs and register through the entry point."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import pytest
from omegaconf import OmegaConf

from flint.config import compose_config
from flint.core.errors import ConfigError
from flint.core.registry import Registry
from flint_sim.commands import SimPreview, SimRecord
from flint_sim.config import PreviewConfig, RecordConfig, WorldConfig, biome_names, to_dataclass

#: Hydra overrides that shrink a world and the camera so commands run in a second or two.
SMALL = [
    "world.size_m=70",
    "world.terrain_cells=64",
    "world.texture_px=512",
    "world.trees=30",
    "world.bushes=20",
    "world.rocks=10",
    "world.logs=4",
    "world.obstacle_band_m=15",
    "world.trail.radius_m=20",
    "camera.width=96",
    "camera.height=51",
]


def _compose(name: str, overrides: list[str]):
    return compose_config(Registry.load(), name, overrides)


@pytest.mark.parametrize(
    ("config_name", "schema"), [("sim_record", RecordConfig), ("sim_preview", PreviewConfig)]
)
def test_packaged_yaml_equals_the_schema_defaults(config_name: str, schema: type) -> None:
    """The composed config holds every field (so any can be overridden) with the dataclass defaults."""
    cfg = _compose(config_name, ["out=x"])
    defaults = OmegaConf.to_container(OmegaConf.structured(schema(out="x")))
    composed = OmegaConf.to_container(cfg)
    assert defaults.pop("world").keys() == composed.pop("world").keys()
    assert composed == defaults


@pytest.mark.parametrize("biome", ["forest", "meadow", "arid"])
def test_every_biome_yaml_is_complete_and_valid(biome: str) -> None:
    cfg = _compose("sim_record", [f"world={biome}", "out=x"])
    world = to_dataclass(WorldConfig, cfg.world, biome)
    assert world.name == biome
    assert set(cfg.world.keys()) == {f.name for f in dataclasses.fields(WorldConfig)}
    assert biome in biome_names()


def test_record_command_writes_a_bag_and_prints_the_rate(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    cfg = _compose("sim_record", ["world=meadow", "seed=2", "duration=1", f"out={out}", *SMALL])
    assert SimRecord(registry=Registry.load()).run(cfg) == 0
    assert (out / "metadata.yaml").is_file()
    assert "frames/s at 96 px width" in capsys.readouterr().out


def test_record_command_without_out_says_what_to_pass() -> None:
    cfg = _compose("sim_record", ["duration=1"])
    with pytest.raises(ConfigError, match="out="):
        SimRecord(registry=Registry.load()).run(cfg)


def test_a_negative_world_seed_is_an_error_not_a_numpy_traceback(tmp_path: Path) -> None:
    for command, name in ((SimRecord, "sim_record"), (SimPreview, "sim_preview")):
        cfg = _compose(name, ["seed=-1", f"out={tmp_path / 'x'}", *SMALL])
        with pytest.raises(ConfigError, match="seed must be 0 or more, got seed=-1"):
            command(registry=Registry.load()).run(cfg)


def test_misspelled_option_is_an_error(tmp_path: Path) -> None:
    cfg = OmegaConf.create({"out": str(tmp_path / "x"), "durration": 3})
    with pytest.raises(ConfigError, match="durration"):
        SimRecord(registry=Registry.load()).run(cfg)


def test_preview_command_writes_a_contact_sheet(tmp_path: Path) -> None:
    out = tmp_path / "sheet.png"
    cfg = _compose("sim_preview", ["world=arid", "frames=2", "spacing_s=1", f"out={out}", *SMALL])
    assert SimPreview(registry=Registry.load()).run(cfg) == 0
    sheet = cv2.imread(str(out))
    assert sheet.shape[0] == 2 * (51 + 4) and sheet.shape[1] == 3 * (96 + 4)


def test_registry_lists_the_commands_and_the_source(monkeypatch) -> None:
    monkeypatch.setenv("FLINT_PLUGINS", "sim")
    reg = Registry.load()
    assert {"sim record", "sim preview"} <= set(reg.names("command"))
    assert "sim" in reg.names("source")
    assert reg.get("command", "sim record").config_name == "sim_record"
    assert ("pkg://flint_sim.conf", "sim") in reg.config_search_paths


def test_rates_that_do_not_divide_the_physics_rate_are_rejected(world) -> None:
    from flint_sim.config import CameraConfig
    from flint_sim.simulation import Simulation

    with pytest.raises(ConfigError, match=r"camera\.rate_hz"):
        Simulation(world, 0, camera=CameraConfig(rate_hz=7.0))


@pytest.mark.parametrize("biome", ["forest", "meadow", "arid"])
def test_biome_yaml_states_only_what_differs_from_the_world_defaults(biome: str) -> None:
    from importlib import resources

    import yaml

    from flint.config import dataclass_defaults

    node = yaml.safe_load(
        (resources.files("flint_sim.conf") / "world" / f"{biome}.yaml").read_text()
    )
    defaults = dataclass_defaults(WorldConfig)

    def repeated(values: dict, dflt: dict, where: str) -> list[str]:
        out = []
        for key, value in values.items():
            if isinstance(value, dict) and isinstance(dflt.get(key), dict):
                out += repeated(value, dflt[key], f"{where}{key}.")
            elif key in dflt and dflt[key] == value:
                out.append(where + key)
        return out

    node.pop("ground")  # a mix, listed whole on purpose
    node.pop("name")  # every biome names itself
    assert repeated(node, defaults, "") == []
