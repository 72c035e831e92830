"""Defaults are stated once (in the dataclasses); every shipped YAML only extends them, and composes."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from flint.config import (
    CORE_OPTIONS,
    FROM_SCHEMA,
    compose_config,
    config_groups,
    config_root,
    dataclass_defaults,
    yaml_groups,
)
from flint.core.ipm import GridSpec
from flint.core.kinds import GROUP_KINDS, KINDS
from flint.core.registry import Registry

CONF = Path(__file__).resolve().parents[1] / "conf"
SCHEMA = "/schema/"


def _group_yamls() -> list[Path]:
    """Every YAML option (core and installed plugins) of a plugin kind's group."""
    reg = Registry.load()
    paths = []
    for group, options in yaml_groups(reg).items():
        if group in GROUP_KINDS:
            paths += [config_root(sp) / group / f"{name}.yaml" for name, sp in options]
    return sorted(paths)


def _extended_schema(node: dict) -> str | None:
    for entry in node.get("defaults", []):
        if isinstance(entry, str) and entry.startswith(SCHEMA):
            return entry.removeprefix(SCHEMA).split("@")[0]
    return None


@pytest.mark.parametrize("path", _group_yamls(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_a_group_yaml_states_only_what_differs_from_its_plugins_defaults(path: Path) -> None:
    node = yaml.safe_load(path.read_text())
    reg = Registry.load()
    kind = GROUP_KINDS[path.parent.name]
    schema = _extended_schema(node)
    if schema is None:  # a preset naming its plugin (head/stego.yaml: the mlp head + a checkpoint)
        name = node["name"]
    else:
        group, name = schema.split("/")
        assert group == path.parent.name, f"{path.name} extends another group's schema"
        assert "name" not in node, f"{path.name} repeats the selector its schema sets"
    defaults = dataclass_defaults(reg.get(kind.name, name).Config)
    stated = {k: v for k, v in node.items() if k not in ("defaults", "name")}
    assert set(stated) <= set(defaults), f"{path.name} has keys its plugin does not know"
    repeated = [k for k, v in stated.items() if defaults[k] == v]
    assert not repeated, f"{path.name} repeats defaults of {name}'s Config: {repeated}"


@pytest.mark.parametrize(
    "command",
    [
        "run",
        "bench",
        "label",
        "train",
        "eval zero-shot",
        "eval driven-cost",
        "check",
        "report",
        "sim record",
        "sim preview",
    ],
)
def test_primary_configs_extend_their_commands_options(command: str) -> None:
    reg = Registry.load()
    cls = reg.command(command)
    assert cls.options is not None and cls.config_name
    cfg = compose_config(reg, cls.config_name, ["out=x"])
    for field in dataclasses.fields(cls.options):
        assert field.name in cfg, f"{command}: option {field.name} missing from the composed config"


def test_costmap_default_is_the_grid_spec() -> None:
    reg = Registry.load()
    assert ("default", FROM_SCHEMA) in config_groups(reg)["costmap"]
    cfg = compose_config(reg, "run", [])
    assert GridSpec(**OmegaConf.to_container(cfg.costmap)) == GridSpec()


def test_a_plugin_without_yaml_gets_an_option_from_its_config() -> None:
    from flint.testing import fake_plugin

    reg = Registry.load(extra=[("fakes", fake_plugin)])
    cfg = compose_config(reg, "run", ["sink=[recording,mcap]", "backbone=fake"])
    assert cfg.backbone.name == "fake" and cfg.backbone.feature_dim == 8
    assert cfg.sink.recording.name == "recording"
    assert cfg.sink.mcap.path.endswith("/costmap_bag")


def test_an_override_reaches_the_extended_schema() -> None:
    cfg = compose_config(
        Registry.load(), "run", ["source=tartandrive", "source.path=a.bag", "source.every=3"]
    )
    assert cfg.source.name == "bag" and cfg.source.every == 3
    assert cfg.source.ground_offset_m == 1.94


@pytest.mark.parametrize("sinks", ["[mcap]", "[png]", "[mcap,png]"])
def test_run_config_composes_with_sinks(sinks: str) -> None:
    cfg = compose_config(
        Registry.load(), "run", [f"sink={sinks}", "+head=mlp", "head.mlp.checkpoint=x"]
    )
    assert set(cfg.sink) == set(sinks.strip("[]").split(","))
    assert cfg.head.mlp.name == "mlp"
    assert cfg.backbone.name == "efficientnet_lite0"


def _every_config_dataclass() -> list[tuple[str, type]]:
    reg = Registry.load()
    found = [
        (f"{kind.name}/{name}", reg.get(kind.name, name).Config)
        for kind in KINDS
        if kind.group
        for name in reg.names(kind.name)
    ]
    found += [
        (f"command/{name}", reg.command(name).options)
        for name in reg.names("command")
        if reg.command(name).options is not None
    ]
    found += [(f"{g}/{o}", cls) for (g, o), cls in CORE_OPTIONS.items()]
    return found


def test_dataclass_defaults_equal_what_omegaconf_makes_of_every_registered_config() -> None:
    """The fast reading of a Config's defaults gives OmegaConf's own container, for every
    plugin, command and core option installed (nested dataclasses, factories, required)."""
    configs = _every_config_dataclass()
    assert len(configs) > 30
    for label, cls in configs:
        expected = OmegaConf.to_container(OmegaConf.structured(cls), resolve=False)
        assert dataclass_defaults(cls) == expected, label


@dataclass
class _Inner:
    size: tuple[int, int] = (2, 3)


@dataclass
class _Outer:
    need: str
    inner: _Inner = dataclasses.field(default_factory=_Inner)
    items: list[_Inner] = dataclasses.field(default_factory=lambda: [_Inner((1, 1))])
    by_name: dict[str, float] = dataclasses.field(default_factory=lambda: {"a": 1.0})


def test_dataclass_defaults_of_nested_and_required_fields() -> None:
    Outer = _Outer
    got = dataclass_defaults(Outer)
    assert got == OmegaConf.to_container(OmegaConf.structured(Outer), resolve=False)
    assert got == {
        "need": "???",
        "inner": {"size": [2, 3]},
        "items": [{"size": [1, 1]}],
        "by_name": {"a": 1.0},
    }
