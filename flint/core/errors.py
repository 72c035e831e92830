"""Typed exceptions; every message says what went wrong and what to do about it."""


class FlintError(Exception):
    """Base class of every error FLINT raises on purpose."""


class PluginError(FlintError):
    """A plugin is missing, misnamed, duplicated or does not implement its interface."""


class UnknownPluginError(PluginError, KeyError):
    """A configured plugin name is not registered."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class ConfigError(FlintError):
    """A configuration value is missing, misspelled or inconsistent."""


class CheckpointError(FlintError):
    """A head or backbone checkpoint is unreadable, not safetensors, or made for another model."""


class FrameError(FlintError, ValueError):
    """One frame is unusable (bad encoding, NaN pose, mismatched size); the run skips it."""


class SkipFrame(FrameError):
    """A frame that cannot be used; ``reason`` is the category a source counts it under."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason
        self.detail = detail


class SourceError(FlintError):
    """A whole input is unusable (corrupt bag, missing topic, no camera info)."""


class OutputError(FlintError):
    """An output cannot be written (disk full, folder not writable); the run stops, keeping what
    it wrote."""


def require_options(command: str, *rules: tuple[bool, str]) -> None:
    """A :class:`ConfigError` naming every ``(holds, "what the option must be")`` rule that does
    not hold, so a bad number fails before anything loads; nothing when all hold."""
    broken = [what for holds, what in rules if not holds]
    if broken:
        raise ConfigError(f"{command}: " + "; ".join(broken))
