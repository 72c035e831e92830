"""The ``Command`` plugin kind: ``flint <name>``, run with a composed config and the run's registry."""

from __future__ import annotations

from abc import abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

from flint.core.interfaces import Plugin

if TYPE_CHECKING:  # annotation only: the registry imports the kinds table, which imports this
    from flint.core.registry import Registry


class Command(Plugin):
    """A ``flint <name>`` command.

    ``config_name`` is its primary Hydra config (None: no config). ``options`` is the dataclass
    of that config's own top-level keys: its defaults and field docstrings are the only place
    those are stated (the YAML extends it, ``--help`` lists it). The CLI builds a command with
    the registry it loaded, so a command never discovers plugins on its own.
    """

    help: ClassVar[str] = ""
    config_name: ClassVar[str | None] = None
    options: ClassVar[type | None] = None

    def __init__(self, config: Any = None, *, registry: Registry) -> None:
        super().__init__(config)
        self.registry = registry

    @abstractmethod
    def run(self, cfg: Any) -> int:
        """Run with the composed config (``None`` when ``config_name`` is None); return exit code."""
