"""The pluggy markers of FLINT's hooks. ``flint`` itself imports this module, so it stays light
(pluggy only): ``import flint`` must not pull torch in (an ``executor=ray`` command line
connects to its cluster before the heavy imports, :func:`flint.executor.ray.connect_early`)."""

from __future__ import annotations

import pluggy

PROJECT = "flint"
"""The pluggy project name: hook implementations are marked ``@flint.hookimpl``."""
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)
