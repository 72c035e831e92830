"""FLINT: fast, lightweight, CPU-only traversability estimation for off-road robots."""

import pluggy

hookimpl = pluggy.HookimplMarker("flint")
"""Marks a plugin module's hook implementations (:mod:`flint.core.hookspecs`). Defined here,
not imported from there, so that ``import flint`` stays light (no torch): the command line
connects to a Ray cluster before it loads the plugins."""

__version__ = "0.1.0"

__all__ = ["__version__", "hookimpl"]
