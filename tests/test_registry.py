"""The plugin registry: entry points, validation, duplicates, unknown names, env controls."""

from __future__ import annotations

import importlib.metadata as md
from dataclasses import dataclass

import pytest

from flint import hookimpl
from flint.core.errors import ConfigError, PluginError, UnknownPluginError
from flint.core.interfaces import Backbone, CostmapSink, LabelStrategy
from flint.core.registry import Registry
from flint.testing import FakeBackbone, RecordingSink, fake_plugin


class _Plugin:
    """A plugin object whose hooks register the given objects."""

    def __init__(self, **objects: object) -> None:
        self.objects = objects

    @hookimpl
    def register_backbones(self, register):  # type: ignore[no-untyped-def]
        for obj in self.objects.get("backbones", []):
            register(obj)

    @hookimpl
    def register_configs(self, register):  # type: ignore[no-untyped-def]
        for path in self.objects.get("configs", []):
            register(path)


def test_builtins_load_through_the_flint_entry_point_group() -> None:
    eps = {
        ep.name: ep for ep in md.entry_points(group="flint") if ep.dist and ep.dist.name == "flint"
    }
    assert {
        "builtin_backbones",
        "builtin_heads",
        "builtin_io",
        "builtin_run",
        "builtin_bench",
    } <= set(eps)
    reg = Registry.load()
    info = reg.info("backbone", "efficientnet_lite0")
    assert (info.distribution, info.plugin) == ("flint", "builtin_backbones")
    assert {"run", "plugins"} <= set(reg.names("command"))
    assert (
        "mlp" in reg.names("head") and "bag" in reg.names("source") and "mcap" in reg.names("sink")
    )


def test_each_load_is_a_fresh_registry() -> None:
    with_fakes = Registry.load(extra=[("fakes", fake_plugin)])
    plain = Registry.load()
    assert "fake" in with_fakes.names("backbone")
    assert "fake" not in plain.names("backbone")
    assert with_fakes.pm is not plain.pm


def test_misspelled_hook_fails_loudly() -> None:
    class Typo:
        @hookimpl
        def register_backbone(self, register):  # type: ignore[no-untyped-def]
            pass

    with pytest.raises(PluginError, match="register_backbone"):
        Registry.load(extra=[("typo", Typo())])


class NotABackbone:
    name = "nope"


class Abstract(Backbone):
    name = "abstract"


class Nameless(FakeBackbone):
    name = ""


@pytest.mark.parametrize(
    ("obj", "message"),
    [
        (NotABackbone, "not a subclass of Backbone"),
        (Abstract, "does not implement forward"),
        (Nameless, "no 'name'"),
        (RecordingSink, "not a subclass of Backbone"),
    ],
)
def test_objects_are_validated_against_their_abc(obj: type, message: str) -> None:
    with pytest.raises(PluginError, match=message):
        Registry.load(extra=[("bad", _Plugin(backbones=[obj]))])


def test_duplicate_names_are_rejected_naming_both_plugins() -> None:
    with pytest.raises(PluginError, match=r"registered twice: by one .* and by two"):
        Registry.load(
            extra=[
                ("one", _Plugin(backbones=[FakeBackbone])),
                ("two", _Plugin(backbones=[FakeBackbone])),
            ]
        )


def test_unknown_name_lists_what_exists_and_the_closest() -> None:
    reg = Registry.load(extra=[("fakes", fake_plugin)])
    with pytest.raises(UnknownPluginError) as err:
        reg.get("backbone", "efficentnet_lite0")
    msg = str(err.value)
    assert "Available: dinov3_vits16, efficientnet_lite0, fake." in msg
    assert "Did you mean 'efficientnet_lite0'?" in msg


def test_unknown_first_party_name_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLINT_DISABLE_PLUGIN_AUTOLOAD", "1")  # flint-sam3 not loaded
    with pytest.raises(UnknownPluginError, match=r"flint-sam3: pip install -e plugins/sam3"):
        Registry.load().get("segmenter", "sam3")


def test_no_install_hint_for_a_plugin_that_is_loaded() -> None:
    with pytest.raises(UnknownPluginError) as err:
        # flint-stego is loaded and has no segmenter: nothing to install
        Registry.load().get("segmenter", "stego_clusters")
    assert "pip install" not in str(err.value)


def test_disable_autoload_keeps_only_builtins(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("FLINT_PLUGINS", raising=False)
    monkeypatch.setenv("FLINT_DISABLE_PLUGIN_AUTOLOAD", "1")
    reg = Registry.load()
    assert set(reg.distributions()) == {"flint"}
    assert "efficientnet_lite0" in reg.names("backbone")


def test_flint_plugins_selects_named_plugins(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLINT_PLUGINS", "traj")
    reg = Registry.load()
    assert set(reg.distributions()) == {"flint", "flint-traj"}


def test_flint_plugins_with_unknown_name(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLINT_PLUGINS", "traj,nosuch")
    with pytest.raises(
        PluginError, match=r"nosuch, which are not installed; installed plugins: .*traj"
    ):
        Registry.load()


def test_bad_config_search_path_is_rejected() -> None:
    with pytest.raises(PluginError, match="pkg://"):
        Registry.load(extra=[("cfg", _Plugin(configs=["flint_x/conf"]))])


@dataclass
class _Opts:
    size: int = 3
    """A number."""
    label: str = "a"
    """A word."""


class Optioned(RecordingSink):
    name = "optioned"
    Config = _Opts


def test_create_validates_options() -> None:
    class P:
        @hookimpl
        def register_sinks(self, register):  # type: ignore[no-untyped-def]
            register(Optioned)

    reg = Registry.load(extra=[("p", P())])
    sink = reg.create("sink", "optioned", {"name": "optioned", "size": 5})
    assert isinstance(sink, CostmapSink) and sink.config.size == 5 and sink.config.label == "a"
    with pytest.raises(
        ConfigError, match=r"no option 'sise'.*options are: size, label.*Did you mean 'size'"
    ):
        reg.create("sink", "optioned", {"sise": 5})
    with pytest.raises(ConfigError, match="size"):
        reg.create("sink", "optioned", {"size": "many"})


def test_a_value_of_the_wrong_type_is_one_line_naming_the_command_line_key() -> None:
    reg = Registry.load()
    with pytest.raises(ConfigError) as info:
        reg.create("source", "bag", {"path": "x", "tolerance_s": "abc"})
    message = str(info.value)
    assert "\n" not in message, message
    assert message.startswith("source 'bag': source.tolerance_s: Value 'abc'"), message


def test_a_required_option_left_out_names_the_command_line_key() -> None:
    reg = Registry.load()
    with pytest.raises(
        ConfigError,
        match=r"backbone 'dinov3_vits16' needs 'weights' \(no default\): pass backbone\.weights=",
    ):
        reg.create("backbone", "dinov3_vits16", {})
    with pytest.raises(ConfigError, match=r"pass head\.mlp\.checkpoint=<value>"):
        reg.create("head", "mlp", {"checkpoint": "???"})


def test_label_strategy_kind_is_checked() -> None:
    class P:
        @hookimpl
        def register_label_strategies(self, register):  # type: ignore[no-untyped-def]
            register(FakeBackbone)

    with pytest.raises(PluginError, match=f"not a subclass of {LabelStrategy.__name__}"):
        Registry.load(extra=[("p", P())])
