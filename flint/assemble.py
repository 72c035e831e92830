"""Building a run's objects from a composed config: the API every command and plugin uses.

A command composes its config (:func:`flint.config.compose_config`), then asks this module for
its plugins and options. Every function checks strictly: an unknown option or plugin name is a
:class:`~flint.core.errors.ConfigError` / :class:`~flint.core.errors.UnknownPluginError` that
lists what exists.

- :func:`build_plugin`: the one object of a single-node group (``source``, ``backbone``);
- :func:`build_group`: every node of a several-node group (``head``, ``sink``, ``strategy``);
- :func:`build_config_for`: a plain options dataclass (``GridSpec``) from a node;
- :func:`top_level_options`: a command's ``options`` dataclass from its config's top level;
- :func:`apply_process_options`: logging and torch threads, first thing in a command
  (:func:`set_threads` alone to switch thread counts, as the bench does; ``threads=0`` returns
  the governor that adapts them to the load);
- :func:`write_report`: a command's JSON report (``out=``), its folder made.

Every group selects its plugin by ``name``; in a several-node group it defaults to the node's
key (``sink.mcap`` is the ``mcap`` sink).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from flint.core.errors import ConfigError
from flint.core.kinds import PLUGIN_KINDS
from flint.core.registry import SELECTOR_KEY, Registry, build_config
from flint.core.threads import ThreadGovernor
from flint.io.outputs import output_error

__all__ = [
    "apply_process_options",
    "build_config_for",
    "build_group",
    "build_plugin",
    "set_threads",
    "top_level_options",
    "write_report",
]


def apply_process_options(log_level: str, threads: int) -> ThreadGovernor | None:
    """Logging format and level, and torch's intra-op threads (:func:`set_threads`)."""
    logging.basicConfig(level=log_level, format="%(levelname)s %(name)s: %(message)s")
    return set_threads(threads)


def set_threads(threads: int) -> ThreadGovernor | None:
    """torch's intra-op thread count: ``threads`` > 0 fixes it; 0 (auto) starts at the CPUs
    this process may use (affinity mask, cgroup quota) and returns the
    :class:`~flint.core.threads.ThreadGovernor` that, handed to a ``Pipeline``, gives torch
    only the cores other processes leave free while it runs; a negative count is a ConfigError."""
    if threads < 0:
        raise ConfigError(
            f"threads must be 0 (auto: the CPUs free for this process) or a count, got {threads}"
        )
    if threads > 0:
        torch.set_num_threads(int(threads))
        return None
    governor = ThreadGovernor()
    torch.set_num_threads(governor.cpus)
    return governor


def build_config_for(cls: type, node: Mapping[str, Any] | DictConfig) -> Any:
    """A plain dataclass (not a plugin) from a config node, checked like a plugin's options."""
    holder = type("_Holder", (), {"Config": cls})
    return build_config(holder, node, cls.__name__)


def build_plugin(registry: Registry, kind: str, node: Mapping[str, Any] | DictConfig) -> Any:
    """The ``kind`` plugin a single config node selects by its ``name`` and configures."""
    name = node.get(SELECTOR_KEY) if node else None
    if not name:
        options = ", ".join(registry.names(kind)) or "none installed"
        raise ConfigError(f"the {kind} config has no '{SELECTOR_KEY}' (options: {options})")
    return registry.create(kind, str(name), node)


def build_group(registry: Registry, kind: str, cfg: DictConfig) -> dict[str, Any]:
    """Every node of ``kind``'s several-node group in ``cfg``, by node key, in config order."""
    group = PLUGIN_KINDS[kind].group
    node = cfg.get(group) if group else None
    built = {}
    for key, sub in (node or {}).items():
        name = sub.get(SELECTOR_KEY) or key
        built[str(key)] = registry.create(kind, str(name), sub)
    return built


def top_level_options(cls: type, cfg: DictConfig) -> Any:
    """The ``cls`` dataclass from the top-level keys of a composed config (groups left out)."""
    names = {f.name for f in fields(cls)}
    node = {k: v for k, v in cfg.items() if k in names or not OmegaConf.is_dict(v)}
    return build_config_for(cls, OmegaConf.create(node))


def write_report(path: str, report: Any) -> Path:
    """Write ``report`` as indented JSON to ``path`` (folders made) and say where."""
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(report, indent=2))
    except OSError as exc:
        raise output_error(out, exc) from exc
    print(f"report: {out}")
    return out
