"""``flint <command> [hydra overrides]``: the command word picks a registered command, the rest
goes to Hydra (which has no subcommands of its own)."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from flint import __version__
from flint.core.errors import FlintError
from flint.core.interrupts import signal_of, signals_interrupt
from flint.executor.ray import connect_early, release_early

if TYPE_CHECKING:
    from flint.core.registry import Registry

# torch, the plugins and Hydra are imported by the command (:func:`_command`), after an
# ``executor=ray`` command line has connected to its cluster (:func:`connect_early`)
__all__ = ["main", "match_command", "overview"]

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


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; SIGTERM ends it like Ctrl-C (outputs closed, exit 128 + signal)."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        with signals_interrupt():
            return _main(args)
    except FlintError as exc:
        print(f"flint: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print("flint: interrupted", file=sys.stderr)
        return 128 + signal_of(exc)


def _main(args: list[str]) -> int:
    if args[:1] == ["--version"]:
        print(f"flint {__version__}")
        return 0
    early = connect_early(args)  # executor=ray: the workers import while this process does
    try:
        return _command(args)
    finally:
        if early:
            release_early()


def _command(args: list[str]) -> int:
    from flint.config import compose_config
    from flint.core.registry import Registry
    from flint.help import command_help

    registry = Registry.load()
    if not args or args[0] in ("-h", "--help", "help"):
        print(overview(registry))
        return 0
    name, rest = match_command(args, registry.names("command"))
    group = sorted(n for n in registry.names("command") if n.split()[0] == args[0] and " " in n)
    if name is None and group:
        print(f"'{args[0]}' is a group of commands: {', '.join(group)} (flint {group[0]} --help)")
        return 0 if {"-h", "--help"} & set(args) else 2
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
