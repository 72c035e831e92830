"""Where FLINT's first-party plugin distributions live in a FLINT checkout, as install hints.

This is repository-layout knowledge, so it is a plugin, not core: an unknown ``stego`` or
``sim record`` then says which distribution provides it and how to install it.
"""

from __future__ import annotations

from collections.abc import Callable

from flint import hookimpl

FIRST_PARTY: dict[str, tuple[str, str]] = {
    "traj": ("flint-traj", "plugins/traj"),
    "sam3": ("flint-sam3", "plugins/sam3"),
    "stego": ("flint-stego", "plugins/stego"),
    "hltm": ("flint-hltm", "plugins/hltm"),
    "sim": ("flint-sim", "plugins/sim"),
}
"""Name prefix → (distribution, folder in the repository)."""


@hookimpl
def register_install_hints(register: Callable[[str, str, str], None]) -> None:
    for prefix, (distribution, folder) in FIRST_PARTY.items():
        register(prefix, distribution, f"pip install -e {folder} (from a FLINT checkout)")
