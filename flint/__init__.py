"""FLINT: fast, lightweight, CPU-only traversability estimation for off-road robots."""

from flint.core.markers import hookimpl  # pluggy only: ``import flint`` pulls no torch in

__version__ = "0.1.0"

__all__ = ["__version__", "hookimpl"]
