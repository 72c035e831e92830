"""Entry point of the ``flint-sim`` distribution: commands (``flint sim …``, ``flint arena``),
the live source, the ``oracle`` segmenter and configs.

Registration imports only light modules; pybullet is imported when a world is built.
"""

from __future__ import annotations

from collections.abc import Callable

from flint import hookimpl
from flint.core.hookspecs import Register


@hookimpl
def register_commands(register: Register) -> None:
    from flint_sim.arena.command import ArenaCommand
    from flint_sim.commands import SimAudit, SimPreview, SimRecord

    register(SimRecord)
    register(SimPreview)
    register(SimAudit)
    register(ArenaCommand)


@hookimpl
def register_sources(register: Register) -> None:
    from flint_sim.source import SimSource

    register(SimSource)


@hookimpl
def register_segmenters(register: Register) -> None:
    from flint_sim.oracle import OracleSegmenter

    register(OracleSegmenter)


@hookimpl
def register_configs(register: Callable[[str], None]) -> None:
    register("pkg://flint_sim.conf")
