"""``flint <command> [hydra overrides]``: the command word picks a registered command, the rest
goes to Hydra (which has no subcommands of its own)."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from flint import __version__
from flint.config import compose_config, config_groups
from flint.core.errors import FlintError
from flint.core.kinds import KINDS
from flint.core.registry import Registry, describe_config, describe_fields

USAGE = "usage: flint <command> [key=value ...] [+group=option ...]   (flint <command> --help)"


def match_command(argv: Sequence[str], names: Sequence[str]) -> tuple[str | None, list[str]]:
    """The longest registered command name that prefixes ``argv`` (names may be several words)."""
    for name in sorted(names, key=lambda n: -len(n.split())):
        words = name.split()
        if list(argv[: len(words)]) == words:
            return name, list(argv[len(words) :])
    return None, list(argv)


def overview(registry: Registry) -> str:
    lines = [USAGE, "", "commands:"]
    for name in registry.names("command"):
        lines.append(f"  {name:<16} {registry.command(name).help}")
    return "\n".join(lines)


def command_help(registry: Registry, name: str) -> str:
    """Help for one command: its description, config groups with their options, plugin options."""
    cls = registry.command(name)
    lines = [f"usage: flint {name} [key=value ...] [+group=option ...]", "", cls.help]
    if cls.options is not None:
        lines += ["", "options (set with key=value):"]
        lines += [f"  {k}={v}" for k, v in describe_fields(cls.options)]
    if cls.config_name:
        lines += ["", "config groups (select with group=option, add with +group=option):"]
        for group, options in sorted(config_groups(registry).items()):
            lines.append(f"  {group:<12} {', '.join(sorted(o for o, _ in options))}")
        lines += ["", "plugin options (set with <group>.<option>=value):"]
        for kind in (k.name for k in KINDS if k.group):
            for pname in registry.names(kind):
                opts = ", ".join(f"{k}={v}" for k, v in describe_config(registry.get(kind, pname)))
                lines.append(f"  {kind} {pname}: {opts or '(none)'}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        return _main(args)
    except FlintError as exc:
        print(f"flint: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flint: interrupted", file=sys.stderr)
        return 130


def _main(args: list[str]) -> int:
    if args[:1] == ["--version"]:
        print(f"flint {__version__}")
        return 0
    registry = Registry.load()
    if not args or args[0] in ("-h", "--help", "help"):
        print(overview(registry))
        return 0
    name, rest = match_command(args, registry.names("command"))
    if name is None:
        print(
            f"flint: error: {registry.unknown_name_message('command', args[0])}",
            file=sys.stderr,
        )
        print(USAGE, file=sys.stderr)
        return 2
    if "-h" in rest or "--help" in rest:
        print(command_help(registry, name))
        return 0
    cls = registry.command(name)
    cfg = compose_config(registry, cls.config_name, rest) if cls.config_name else None
    return cls(registry=registry).run(cfg)


if __name__ == "__main__":
    sys.exit(main())
