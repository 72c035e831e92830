"""Hydra composition for ``flint <command>``: the core's ``conf/`` plus plugin search paths.

Hydra finds a primary config only in its main config module, so the module that holds the
command's primary config becomes the main one and every other search path (the core's and the
plugins', registered through ``register_configs``) is added with ``hydra.searchpath``. This uses
``pkg://`` paths only, so editable installs work (Hydra's ``hydra_plugins`` scanning does not).

Defaults are stated once, in the dataclasses: before composing, every registered plugin's
``Config`` is stored in Hydra's ConfigStore as ``schema/<group>/<name>`` (plus its selector
``name``), every command's ``options`` as ``schema/command/<config_name>``, and the core's
``GridSpec`` as ``costmap/default``. A YAML option extends its schema
(``defaults: [/schema/sink/mcap@_here_]``) and states only what differs; a plugin without a YAML
option gets one made from its schema (``sink=recording`` works for any registered sink).
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib.resources
import re
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from hydra import compose, initialize_config_dir, initialize_config_module
from hydra.core.config_store import ConfigStore
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from flint.core.errors import ConfigError
from flint.core.ipm import GridSpec
from flint.core.kinds import GROUP_KINDS, KINDS
from flint.core.registry import SELECTOR_KEY, Registry, unknown_name_message
from flint.executor import EXECUTORS

CORE_SEARCH_PATH = "pkg://flint.conf"
SCHEMA_GROUP = "schema"
"""ConfigStore group of the schemas made from dataclasses (``schema/sink/mcap``)."""
MISSING_VALUE = "???"
"""OmegaConf's mark of a value that must be given."""
FROM_SCHEMA = "(from its dataclass)"
"""The 'search path' of a group option made from a plugin's Config, for listings."""
CORE_OPTIONS: dict[tuple[str, str], type] = {
    ("costmap", "default"): GridSpec,
    **{("executor", name): cls.Options for name, cls in EXECUTORS.items()},
}
"""Group options of the core that are a dataclass's defaults, with no YAML (the costmap grid;
``executor=local|ray``, which runs the tasks of ``flint label`` and ``flint eval``)."""

if not OmegaConf.has_resolver("now"):
    OmegaConf.register_new_resolver("now", lambda fmt: datetime.now().strftime(fmt))


def search_paths(registry: Registry) -> list[str]:
    """The core's config path first, then each plugin's, in registration order."""
    return [CORE_SEARCH_PATH, *(p for p, _ in registry.config_search_paths)]


def config_root(path: str) -> Path:
    """The folder a ``pkg://`` or ``file://`` config search path points at."""
    if path.startswith("pkg://"):
        module = path.removeprefix("pkg://").replace("/", ".")
        try:
            return Path(str(importlib.resources.files(module)))
        except ModuleNotFoundError as exc:
            raise ConfigError(
                f"config search path {path} names a module that is not installed"
            ) from exc
    return Path(path.removeprefix("file://"))


def yaml_groups(registry: Registry) -> dict[str, list[tuple[str, str]]]:
    """Every config group with YAML options, and the search path providing each option."""
    groups: dict[str, list[tuple[str, str]]] = {}
    for sp in search_paths(registry):
        root = config_root(sp)
        for yaml in sorted(root.rglob("*.yaml")):
            rel = yaml.relative_to(root)
            if len(rel.parts) > 1:
                groups.setdefault("/".join(rel.parts[:-1]), []).append((yaml.stem, sp))
    return groups


def config_groups(registry: Registry) -> dict[str, list[tuple[str, str]]]:
    """Every config group and its options: YAML ones with their search path, the rest made
    from a dataclass (marked :data:`FROM_SCHEMA`)."""
    groups = yaml_groups(registry)
    for group, option in _schema_options(registry, groups):
        groups.setdefault(group, []).append((option, FROM_SCHEMA))
    return groups


def _schema_options(
    registry: Registry, yaml: dict[str, list[tuple[str, str]]]
) -> list[tuple[str, str]]:
    have = {(g, o) for g, opts in yaml.items() for o, _ in opts}
    wanted = [(k.group, n) for k in KINDS if k.group for n in registry.names(k.name)]
    wanted += list(CORE_OPTIONS)
    return [(g, o) for g, o in wanted if (g, o) not in have]


def dataclass_defaults(cls: type) -> dict[str, Any]:
    """A dataclass's fields and defaults as a plain dict (``'???'`` where one is required).

    The same dict as ``OmegaConf.to_container(OmegaConf.structured(cls), resolve=False)``
    (tested on every registered config), read straight off the dataclass: OmegaConf's way
    costs ~10 ms a class, and every command stores about a hundred of them before composing.
    """
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.default is not dataclasses.MISSING:
            value: Any = f.default
        elif f.default_factory is not dataclasses.MISSING:
            value = f.default_factory()
        else:
            value = MISSING_VALUE
        out[f.name] = _plain(value)
    return out


def _plain(value: Any) -> Any:
    """A default as OmegaConf's container would hold it: dataclasses as dicts, tuples as lists."""
    if dataclasses.is_dataclass(value):
        if isinstance(value, type):
            return dataclass_defaults(value)
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value) if f.init}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def store_schemas(registry: Registry) -> None:
    """Put every dataclass-defined config of this registry into Hydra's ConfigStore.

    The store is Hydra's process-wide singleton; the groups FLINT owns in it are emptied first,
    so a run sees exactly its own registry's plugins.
    """
    cs = ConfigStore.instance()
    owned = {SCHEMA_GROUP, *(k.group for k in KINDS if k.group), *(g for g, _ in CORE_OPTIONS)}
    for group in owned:
        cs.repo.pop(group, None)
    for kind in KINDS:
        for name in registry.names(kind.name) if kind.group else ():
            node = _plugin_node(registry, kind.name, name)
            cs.store(group=f"{SCHEMA_GROUP}/{kind.group}", name=name, node=node)
    for name in registry.names("command"):
        cls = registry.command(name)
        if cls.options is not None and cls.config_name:
            node = dataclass_defaults(cls.options)
            cs.store(group=f"{SCHEMA_GROUP}/command", name=cls.config_name, node=node)
    for group, option in _schema_options(registry, yaml_groups(registry)):
        if group not in GROUP_KINDS:
            cs.store(group=group, name=option, node=dataclass_defaults(CORE_OPTIONS[group, option]))
            continue
        kind = GROUP_KINDS[group]
        package = f"{group}.{option}" if kind.several else group
        cs.store(
            group=group,
            name=option,
            node=_plugin_node(registry, kind.name, option),
            package=package,
        )


def _plugin_node(registry: Registry, kind: str, name: str) -> dict[str, Any]:
    """A plugin's config node: its selector and its Config's defaults."""
    return {SELECTOR_KEY: name, **dataclass_defaults(registry.get(kind, name).Config)}


def _main_path_for(config_name: str, paths: Sequence[str]) -> str:
    for sp in paths:
        if (config_root(sp) / f"{config_name}.yaml").is_file():
            return sp
    raise ConfigError(f"no primary config '{config_name}.yaml' in the search paths {list(paths)}")


def compose_config(registry: Registry, config_name: str, overrides: Sequence[str]) -> DictConfig:
    """Compose ``config_name`` with command-line ``overrides``; errors name the fix."""
    store_schemas(registry)
    paths = search_paths(registry)
    main = _main_path_for(config_name, paths)
    others = [p for p in paths if p != main]
    extra = [f"hydra.searchpath=[{','.join(others)}]"] if others else []
    init = (
        initialize_config_module(main.removeprefix("pkg://"), version_base=None)
        if main.startswith("pkg://")
        else initialize_config_dir(str(config_root(main)), version_base=None)
    )
    try:
        with init:
            cfg = compose(config_name, overrides=[*extra, *overrides])
    except (HydraException, OmegaConfBaseException) as exc:
        raise ConfigError(_explain(exc, overrides, registry, config_name)) from exc
    if "hydra" in cfg:
        with _unlocked(cfg):
            del cfg["hydra"]
    return cfg


class _unlocked:
    def __init__(self, cfg: DictConfig) -> None:
        self.cfg = cfg

    def __enter__(self) -> None:
        OmegaConf.set_struct(self.cfg, False)

    def __exit__(self, *exc: object) -> None:
        OmegaConf.set_struct(self.cfg, True)


def _explain(exc: Exception, overrides: Sequence[str], registry: Registry, config_name: str) -> str:
    msg = str(exc).strip()
    missing = re.search(r"Could not (?:find|load) '([\w/]+)/([^'/]+)'", msg)
    unknown = re.match(r"Could not override '([\w.]+)'", msg)
    if unknown:
        return _unknown_key(registry, config_name, overrides, unknown.group(1))
    if missing:
        msg = _unknown_option(registry, missing.group(1), missing.group(2))
    elif "An item is already at" in msg:
        group = msg.split("'")[1] if "'" in msg else ""
        options = sorted(o for o, _ in config_groups(registry).get(group, []))
        msg += f"\n(options of '{group}': {', '.join(options) or 'none installed'})"
    for ov in overrides:
        if "=" in ov:
            for option in ov.split("=", 1)[1].strip("[]").split(","):
                hint = registry.install_hint(option.strip())
                if hint and option.strip() in msg and hint not in msg:
                    msg += f"\n{hint}"
    if "Could not override" in msg or "not in struct" in msg:
        msg += "\n(add a new key with '+key=value'; see 'flint <command> --help' for the options)"
    return msg


def _unknown_key(registry: Registry, config_name: str, overrides: Sequence[str], key: str) -> str:
    """'unknown option source.pth: did you mean source.path?', from the keys the config has
    there (composed again without the misspelt override); a '+' only for a free-form map."""
    rest = [o for o in overrides if not o.lstrip("~").startswith(f"{key}=")]
    parent, _, leaf = key.rpartition(".")
    try:
        cfg = compose_config(registry, config_name, rest)
    except ConfigError:
        return f"unknown option '{key}'; see 'flint <command> --help' for the options"
    node = OmegaConf.select(cfg, parent) if parent else cfg
    if node is None and parent.count(".") == 1 and parent.split(".")[0] in GROUP_KINDS:
        group, name = parent.split(".")
        return (
            f"unknown option '{key}': there is no {group} '{name}' in this run; add it with "
            f"+{group}={name}"
        )
    if not isinstance(node, DictConfig):
        return f"unknown option '{key}': '{parent}' has no options"
    names = sorted(str(k) for k in node)
    if not names:
        return f"'{parent}' is an empty map: add entries with +{key}=<value>"
    where = f"{parent}." if parent else ""
    close = difflib.get_close_matches(leaf, names, n=1)
    hint = f" Did you mean '{where}{close[0]}'?" if close else ""
    return (
        f"unknown option '{key}'.{hint} Options{' of ' + parent if parent else ''}: "
        f"{', '.join(names)}"
    )


def _unknown_option(registry: Registry, group: str, option: str) -> str:
    """'unknown sink option 'mcpa'': what the group offers, the closest one, how to install."""
    options = sorted({o for o, _ in config_groups(registry).get(group, [])})
    return unknown_name_message(f"{group} option", option, options, registry.install_hint(option))
