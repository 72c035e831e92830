"""The one table of plugin kinds: each kind's ABC, the hook that registers it, its config group.

Adding a kind (a planner, an executor) is one entry here: the hookspec, the registry's lookup
table, the ABC check and the config group that selects it all come from this table.
"""

from __future__ import annotations

from dataclasses import dataclass

from flint.core.command import Command
from flint.core.interfaces import (
    Backbone,
    CostmapSink,
    FrameSource,
    Head,
    LabelStrategy,
    Planner,
    Plugin,
    Segmenter,
)


@dataclass(frozen=True)
class PluginKind:
    """One extension point of FLINT."""

    name: str
    """The kind's name in the registry and in error messages (``"backbone"``)."""
    base: type[Plugin]
    """The ABC every registered object of this kind subclasses."""
    hook: str
    """The register-callback hook a plugin implements to provide objects of this kind."""
    description: str
    """What objects of this kind do, for the hook's docstring and ``flint plugins``."""
    group: str | None = None
    """The Hydra config group whose nodes select and configure objects of this kind."""
    several: bool = False
    """The group holds several named nodes (``sink.mcap``, ``sink.dds``) instead of one."""


KINDS: tuple[PluginKind, ...] = (
    PluginKind("backbone", Backbone, "register_backbones", "feature extractors", "backbone"),
    PluginKind("head", Head, "register_heads", "per-patch scorers", "head", several=True),
    PluginKind(
        "strategy",
        LabelStrategy,
        "register_label_strategies",
        "self-supervised label strategies",
        "strategy",
        several=True,
    ),
    PluginKind("segmenter", Segmenter, "register_segmenters", "instance segmenters", "segmenter"),
    PluginKind("sink", CostmapSink, "register_sinks", "costmap outputs", "sink", several=True),
    PluginKind("source", FrameSource, "register_sources", "frame inputs", "source"),
    PluginKind("planner", Planner, "register_planners", "path planners on costmaps", "planner"),
    PluginKind("command", Command, "register_commands", "``flint <name>`` commands"),
)

PLUGIN_KINDS: dict[str, PluginKind] = {kind.name: kind for kind in KINDS}
"""The kinds by name."""

GROUP_KINDS: dict[str, PluginKind] = {k.group: k for k in KINDS if k.group is not None}
"""The kinds by the config group that selects them."""
