"""The hooks a FLINT plugin implements, in the register-callback style.

A plugin module defines any of these functions decorated with ``flint.hookimpl``
and calls ``register`` once per object it provides:

- one hook per plugin kind, named in :data:`flint.core.kinds.KINDS` (``register_backbones``,
  ``register_heads``, ``register_label_strategies``, ``register_segmenters``,
  ``register_sinks``, ``register_sources``, ``register_planners``,
  ``register_commands``): ``register(cls)`` with a
  subclass of the kind's ABC; names are unique across all plugins;
- :meth:`FlintHookspecs.register_configs`: Hydra config search paths;
- :meth:`FlintHookspecs.register_install_hints`: how to install plugins that are not installed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from flint.core.kinds import KINDS, PluginKind
from flint.core.markers import hookimpl, hookspec

__all__ = ["FlintHookspecs", "Register", "hookimpl", "hookspec"]

Register = Callable[[Any], None]


class FlintHookspecs:
    """Every hook FLINT defines (the per-kind ones are added from the kinds table below)."""

    @staticmethod
    @hookspec
    def register_configs(register: Callable[[str], None]) -> None:
        """Register Hydra config search paths, e.g. ``"pkg://flint_stego.conf"``.

        The groups found there (``head/stego.yaml``…) compose like the core's own, so
        ``flint run +head=stego`` works as soon as the plugin is installed, editable or not.
        """

    @staticmethod
    @hookspec
    def register_install_hints(register: Callable[[str, str, str], None]) -> None:
        """Register ``(prefix, distribution, install command)`` for plugins that may be missing.

        An unknown name starting with ``prefix`` (``"sim record"``, ``"stego"``) then names the
        distribution that provides it and how to install it.
        """


def _kind_hookspec(kind: PluginKind) -> Any:
    def spec(register: Register) -> None:
        pass

    spec.__name__ = spec.__qualname__ = kind.hook
    spec.__doc__ = (
        f"Register :class:`{kind.base.__module__}.{kind.base.__name__}` subclasses "
        f"({kind.description})."
    )
    return staticmethod(hookspec(spec))


for _kind in KINDS:
    setattr(FlintHookspecs, _kind.hook, _kind_hookspec(_kind))
