"""Plugin discovery and lookup: a fresh pluggy manager per run, fed from entry points.

Built-in plugins are entry points of the ``flint`` distribution itself, loaded through exactly
the path third-party plugins take. Every registered object is checked against the ABC of its
kind, duplicate names are rejected, and an unknown name lists what is available.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import importlib.metadata as md
import inspect
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, cast

import pluggy
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from flint.core.command import Command
from flint.core.errors import ConfigError, PluginError, UnknownPluginError
from flint.core.hookspecs import FlintHookspecs
from flint.core.interfaces import Plugin
from flint.core.kinds import KINDS, PLUGIN_KINDS

ENTRY_POINT_GROUP = "flint"
CORE_DISTRIBUTION = "flint"


@dataclass(frozen=True)
class InstallHint:
    """How to get a plugin that is not installed (registered by ``register_install_hints``)."""

    prefix: str
    """Names that start with this (``"sim"`` matches ``"sim record"`` and ``"sim_world"``)."""
    distribution: str
    """The distribution that provides them."""
    install: str
    """The command that installs it."""

    def matches(self, name: str) -> bool:
        return name.split()[0].split("_")[0] == self.prefix if name.strip() else False

    def message(self, name: str) -> str:
        return f"'{name}' comes with the plugin {self.distribution}: {self.install}"


@dataclass(frozen=True)
class PluginInfo:
    """One registered object and where it came from."""

    name: str
    kind: str
    obj: type[Plugin]
    plugin: str
    distribution: str
    version: str


@dataclass(frozen=True)
class _Origin:
    plugin: str
    distribution: str
    version: str


def _env_flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() not in ("", "0", "false", "no")


def _entry_points() -> list[md.EntryPoint]:
    return sorted(md.entry_points(group=ENTRY_POINT_GROUP), key=lambda ep: ep.name)


def _origin_of(ep: md.EntryPoint) -> _Origin:
    dist = ep.dist
    if dist is None:
        return _Origin(ep.name, "<unknown>", "")
    return _Origin(ep.name, *_name_and_version(dist))


_DISTRIBUTIONS: dict[str, tuple[str, str]] = {}
"""(name, version) per installed distribution's metadata folder: each lookup parses its
METADATA file, and every entry point of a distribution asks again (57 times a command)."""


def _name_and_version(dist: md.Distribution) -> tuple[str, str]:
    where = str(getattr(dist, "_path", "")) or repr(dist)
    found = _DISTRIBUTIONS.get(where)
    if found is None:
        found = _DISTRIBUTIONS[where] = (dist.metadata["Name"], dist.version)
    return found


class Registry:
    """Every plugin object of one run, by kind and name, plus contributed config search paths."""

    def __init__(self, pm: pluggy.PluginManager, origins: Mapping[str, _Origin]) -> None:
        self.pm = pm
        self._origins = dict(origins)
        self._objects: dict[str, dict[str, PluginInfo]] = {kind: {} for kind in PLUGIN_KINDS}
        self.config_search_paths: list[tuple[str, str]] = []
        self.install_hints: list[InstallHint] = []
        self._collect()

    @classmethod
    def load(cls, *, extra: Iterable[tuple[str, object]] = ()) -> Registry:
        """Build a fresh registry from installed entry points and ``extra`` (name, plugin) pairs.

        ``FLINT_DISABLE_PLUGIN_AUTOLOAD=1`` loads only the built-ins; ``FLINT_PLUGINS=a,b`` loads
        only the named third-party entry points (in addition to the built-ins). Both are read
        here, at call time.
        """
        pm = pluggy.PluginManager(ENTRY_POINT_GROUP)
        pm.add_hookspecs(FlintHookspecs)
        origins: dict[str, _Origin] = {}
        for ep in _selected_entry_points():
            origin = _origin_of(ep)
            try:
                module = ep.load()
            except Exception as exc:  # a broken plugin must name itself, not crash anonymously
                raise PluginError(
                    f"plugin '{ep.name}' from {origin.distribution} failed to import: {exc!r}. "
                    "Fix or uninstall it, or set FLINT_DISABLE_PLUGIN_AUTOLOAD=1 to skip third-party plugins."
                ) from exc
            pm.register(module, name=ep.name)
            origins[ep.name] = origin
        for name, plugin in extra:
            pm.register(plugin, name=name)
            origins[name] = _Origin(name, "<local>", "")
        try:
            pm.check_pending()
        except pluggy.PluginValidationError as exc:
            raise PluginError(f"a plugin implements a hook FLINT does not define: {exc}") from exc
        return cls(pm, origins)

    def _collect(self) -> None:
        for kind in KINDS:
            for impl in getattr(self.pm.hook, kind.hook).get_hookimpls():
                origin = self._origin_for(impl.plugin)
                _call_hook(impl, origin, functools.partial(self._add, kind.name, origin=origin))
        for impl in self.pm.hook.register_configs.get_hookimpls():
            origin = self._origin_for(impl.plugin)
            _call_hook(impl, origin, functools.partial(self._add_config, origin=origin))
        for impl in self.pm.hook.register_install_hints.get_hookimpls():
            _call_hook(impl, self._origin_for(impl.plugin), self._add_hint)

    def _origin_for(self, plugin: object) -> _Origin:
        name = self.pm.get_name(plugin) or repr(plugin)
        return self._origins.get(name, _Origin(name, "<local>", ""))

    def _add(self, kind: str, obj: Any, origin: _Origin) -> None:
        _validate(kind, obj, origin)
        existing = self._objects[kind].get(obj.name)
        if existing is not None:
            raise PluginError(
                f"{kind} '{obj.name}' is registered twice: by {existing.plugin} ({existing.distribution}) "
                f"and by {origin.plugin} ({origin.distribution}); uninstall one or set FLINT_PLUGINS"
            )
        self._objects[kind][obj.name] = PluginInfo(
            obj.name, kind, obj, origin.plugin, origin.distribution, origin.version
        )

    def _add_config(self, path: Any, origin: _Origin) -> None:
        if not isinstance(path, str) or not path.startswith(("pkg://", "file://")):
            raise PluginError(
                f"plugin {origin.plugin} registered config search path {path!r}; "
                "it must be a 'pkg://package.module' or 'file:///abs/dir' string"
            )
        self.config_search_paths.append((path, origin.plugin))

    def _add_hint(self, prefix: str, distribution: str, install: str) -> None:
        self.install_hints.append(InstallHint(prefix, distribution, install))

    def install_hint(self, name: str) -> str | None:
        """How to install the plugin that provides ``name``, if one registered a hint and it is
        not installed."""
        installed = self.distributions()
        for hint in self.install_hints:
            if hint.matches(name) and hint.distribution not in installed:
                return hint.message(name)
        return None

    def unknown_name_message(self, kind: str, name: str) -> str:
        """Error text for an unknown ``kind`` called ``name``: what exists, how to install."""
        return unknown_name_message(kind, name, self.names(kind), self.install_hint(name))

    def names(self, kind: str) -> list[str]:
        return sorted(self._objects[kind])

    def info(self, kind: str, name: str) -> PluginInfo:
        """The registered object of ``kind`` called ``name``, or a helpful :class:`UnknownPluginError`."""
        if kind not in self._objects:
            raise PluginError(f"unknown plugin kind '{kind}'; kinds are {', '.join(PLUGIN_KINDS)}")
        try:
            return self._objects[kind][name]
        except KeyError:
            raise UnknownPluginError(self.unknown_name_message(kind, name)) from None

    def get(self, kind: str, name: str) -> type[Plugin]:
        return self.info(kind, name).obj

    def command(self, name: str) -> type[Command]:
        """The command class called ``name`` (several words allowed, e.g. ``"sim record"``)."""
        return cast("type[Command]", self.get("command", name))

    def create(
        self, kind: str, name: str, options: Mapping[str, Any] | DictConfig | None = None
    ) -> Any:
        """Instantiate a registered object from its options, validated against its ``Config``."""
        cls = self.get(kind, name)
        info = PLUGIN_KINDS.get(kind)
        prefix = ""
        if info is not None and info.group:
            prefix = f"{info.group}.{name}." if info.several else f"{info.group}."
        return cls.from_config(build_config(cls, options or {}, f"{kind} '{name}'", prefix))

    def all(self) -> list[PluginInfo]:
        return [
            info
            for kind in PLUGIN_KINDS
            for info in sorted(self._objects[kind].values(), key=lambda i: i.name)
        ]

    def plugin_origin(self, plugin: str) -> _Origin:
        """Distribution and version of a loaded plugin (entry point) by name."""
        return self._origins.get(plugin, _Origin(plugin, "<local>", ""))

    def distributions(self) -> dict[str, str]:
        """Loaded plugin distributions and their versions."""
        return {o.distribution: o.version for o in self._origins.values()}


def _call_hook(impl: Any, origin: _Origin, register: Callable[..., None]) -> None:
    """Run one plugin's register hook; a missing dependency names the plugin and the package."""
    try:
        impl.function(register=register)
    except ImportError as exc:
        raise PluginError(
            f"plugin '{origin.plugin}' ({origin.distribution}) could not register its objects: {exc}. "
            f"Install the missing package ({exc.name or 'see above'}) or uninstall the plugin"
        ) from exc


def _selected_entry_points() -> list[md.EntryPoint]:
    eps = _entry_points()
    builtins = [ep for ep in eps if _origin_of(ep).distribution == CORE_DISTRIBUTION]
    third = [ep for ep in eps if _origin_of(ep).distribution != CORE_DISTRIBUTION]
    wanted = [p.strip() for p in os.environ.get("FLINT_PLUGINS", "").split(",") if p.strip()]
    if wanted:
        by_name = {ep.name: ep for ep in third}
        missing = [w for w in wanted if w not in by_name]
        if missing:
            raise PluginError(
                f"FLINT_PLUGINS names {', '.join(missing)}, which are not installed; "
                f"installed plugins: {', '.join(sorted(by_name)) or 'none'}"
            )
        return builtins + [by_name[w] for w in wanted]
    if _env_flag("FLINT_DISABLE_PLUGIN_AUTOLOAD"):
        return builtins
    return builtins + third


def _validate(kind: str, obj: Any, origin: _Origin) -> None:
    base = PLUGIN_KINDS[kind].base
    where = f"plugin {origin.plugin} ({origin.distribution})"
    if not (inspect.isclass(obj) and issubclass(obj, base)):
        raise PluginError(
            f"{where} registered {obj!r} as a {kind}, but it is not a subclass of {base.__name__}"
        )
    if inspect.isabstract(obj):
        missing = ", ".join(sorted(getattr(obj, "__abstractmethods__", ())))
        raise PluginError(f"{where}: {kind} {obj.__name__} does not implement {missing}")
    name = getattr(obj, "name", None)
    if not isinstance(name, str) or not name.strip():
        raise PluginError(f"{where}: {kind} {obj.__name__} has no 'name' class attribute")
    if not dataclasses.is_dataclass(obj.Config):
        raise PluginError(f"{where}: {kind} '{name}' Config must be a dataclass")


def unknown_name_message(
    kind: str, name: str, available: list[str], hint: str | None = None
) -> str:
    """Error text for an unknown plugin name: what exists, the closest match, how to install."""
    msg = f"unknown {kind} '{name}'. Available: {', '.join(available) or 'none'}."
    close = difflib.get_close_matches(name, available, n=1)
    if close:
        msg += f" Did you mean '{close[0]}'?"
    if hint:
        msg += " " + hint + "."
    return msg


SELECTOR_KEY = "name"
"""The key of a config node that selects the plugin rather than configuring it (every group)."""


def build_config(
    cls: type[Plugin], options: Mapping[str, Any] | DictConfig, what: str, prefix: str = ""
) -> Any:
    """Merge ``options`` over ``cls.Config``'s defaults; unknown keys, bad types and required
    options left out are errors (``prefix``: the options' path on the command line, such as
    ``backbone.``, for the message)."""
    if isinstance(options, DictConfig):
        raw = OmegaConf.to_container(options, resolve=True)
        opts = {str(k): v for k, v in raw.items()} if isinstance(raw, dict) else {}
    else:
        opts = dict(options)
    opts = {k: v for k, v in opts.items() if k != SELECTOR_KEY}
    fields = [f.name for f in dataclasses.fields(cls.Config)]
    unknown = [k for k in opts if k not in fields]
    if unknown:
        close = [m for k in unknown for m in difflib.get_close_matches(k, fields, n=1)]
        hint = f" Did you mean {', '.join(map(repr, close))}?" if close else ""
        raise ConfigError(
            f"{what} has no option {', '.join(map(repr, unknown))}; its options are: "
            f"{', '.join(fields) or 'none'}.{hint}"
        )
    required = [
        f.name
        for f in dataclasses.fields(cls.Config)
        if f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
        and opts.get(f.name, "???") == "???"
    ]
    if required:
        given = " ".join(f"{prefix}{name}=<value>" for name in required)
        raise ConfigError(
            f"{what} needs {', '.join(map(repr, required))} (no default): pass {given}"
        )
    try:
        merged = OmegaConf.merge(OmegaConf.structured(cls.Config), opts)
        return OmegaConf.to_object(merged)
    except OmegaConfBaseException as exc:
        raise omegaconf_error(what, exc, prefix) from exc
    except ValueError as exc:  # a Config's own checks
        raise ConfigError(f"{what}: {exc}") from exc


def omegaconf_error(what: str, exc: OmegaConfBaseException, prefix: str = "") -> ConfigError:
    """OmegaConf's several-line validation error as one line: the option (``prefix`` + its key)
    and what is wrong with its value."""
    key = getattr(exc, "full_key", None)
    text = str(getattr(exc, "msg", None) or exc).strip()
    first = text.splitlines()[0] if text else type(exc).__name__
    return ConfigError(f"{what}: {f'{prefix}{key}: ' if key else ''}{first}")


def describe_config(cls: type[Plugin]) -> list[tuple[str, str]]:
    """(option, default) pairs of a plugin's Config, for ``--help``."""
    return describe_fields(cls.Config)


def describe_fields(options: type) -> list[tuple[str, str]]:
    """(field, default) pairs of an options dataclass, for ``--help``."""
    out = []
    for f in dataclasses.fields(options):
        if f.default is not dataclasses.MISSING:
            default = repr(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            default = repr(f.default_factory())
        else:
            default = "(required)"
        out.append((f.name, default))
    return out
