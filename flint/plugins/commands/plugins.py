"""``flint plugins``: what is installed (plugins and config groups), and what is not."""

from __future__ import annotations

from typing import Any

from flint.config import config_groups
from flint.core.command import Command
from flint.core.hookspecs import Register, hookimpl
from flint.core.registry import Registry
from flint.core.timing import format_table


class PluginsCommand(Command):
    """List installed plugins: name, kind, distribution, version."""

    name = "plugins"
    help = "list installed plugins (name, kind, distribution, version) and config groups"

    def run(self, cfg: Any) -> int:
        reg = self.registry
        rows = [[i.name, i.kind, i.distribution, i.version, i.plugin] for i in reg.all()]
        for group, options in sorted(config_groups(reg).items()):
            for option, sp in options:
                dist, version = _dist_of_search_path(reg, sp)
                rows.append([f"{group}/{option}", "config", dist, version, sp])
        print(format_table(rows, ["name", "kind", "distribution", "version", "from"]))
        installed = reg.distributions()
        missing = [
            f"{h.distribution} ({h.install})"
            for h in reg.install_hints
            if h.distribution not in installed
        ]
        if missing:
            print("\nplugins not installed: " + ", ".join(missing))
        return 0


def _dist_of_search_path(reg: Registry, sp: str) -> tuple[str, str]:
    for path, plugin in reg.config_search_paths:
        if path == sp:
            info = reg.plugin_origin(plugin)
            return info.distribution, info.version
    from flint import __version__

    return "flint", __version__


@hookimpl
def register_commands(register: Register) -> None:
    register(PluginsCommand)
