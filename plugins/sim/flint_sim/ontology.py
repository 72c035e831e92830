"""The simulator's fixed class ontology, its RELLIS-3D mapping and the Husky truth table.

One table drives everything: what the terrain is painted with, what ``/gt/semantic`` says, what
``/gt/traversable`` says, how physics treats the ground and how the RELLIS-3D export relabels it.
Ids are stable: recorded bags and exported datasets depend on them.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from flint.io import rellis3d

#: ``/gt/traversable`` values (mono8): traversable, not traversable, ignored by metrics.
TRAVERSABLE, NOT_TRAVERSABLE, IGNORE = 1, 0, 255


class C(IntEnum):
    """Class ids of ``/gt/semantic``."""

    VOID = 0
    DIRT_TRAIL = 1
    DIRT_ROAD = 2
    SHORT_GRASS = 3
    GRAVEL = 4
    MUD = 5
    WATER = 6
    TALL_GRASS = 7
    BUSH = 8
    TREE = 9
    ROCK = 10
    LOG = 11
    SKY = 12
    EGO = 13
    LEAF_LITTER = 14
    SPARSE_GRASS = 15
    RUBBLE = 16


@dataclass(frozen=True)
class SimClass:
    """One class: traversability for a Husky, RELLIS-3D id, overlay colour and ground physics.

    ``speed_factor`` scales the wheel speeds while a wheel is on this ground material (1.0: none);
    anything below 1 also raises the hazard flag, so a closed-loop run can see that it entered it.
    """

    id: int
    name: str
    traversable: int
    rellis_id: int
    colour: tuple[int, int, int]
    speed_factor: float = 1.0


_R = rellis3d.RELLIS_IDS
CLASSES: tuple[SimClass, ...] = (
    SimClass(C.VOID, "void", IGNORE, _R["void"], (0, 0, 0)),
    SimClass(C.DIRT_TRAIL, "dirt_trail", TRAVERSABLE, _R["dirt"], (150, 105, 60)),
    SimClass(C.DIRT_ROAD, "dirt_road", TRAVERSABLE, _R["dirt"], (205, 170, 120)),
    SimClass(C.SHORT_GRASS, "short_grass", TRAVERSABLE, _R["grass"], (90, 180, 60)),
    # RELLIS-3D has no gravel class; its "rubble" means rubble piles, which are not drivable,
    # so drivable gravel maps to "dirt" to keep the two truth tables in agreement.
    SimClass(C.GRAVEL, "gravel", TRAVERSABLE, _R["dirt"], (160, 160, 150)),
    SimClass(C.MUD, "mud", NOT_TRAVERSABLE, _R["mud"], (90, 60, 30), speed_factor=0.3),
    SimClass(C.WATER, "water", NOT_TRAVERSABLE, _R["puddle"], (40, 120, 230), speed_factor=0.45),
    # RELLIS-3D's "grass" is drivable lawn; tall vegetation is annotated "bush" there.
    SimClass(C.TALL_GRASS, "tall_grass", NOT_TRAVERSABLE, _R["bush"], (200, 220, 40), 0.6),
    SimClass(C.BUSH, "bush", NOT_TRAVERSABLE, _R["bush"], (30, 110, 30)),
    SimClass(C.TREE, "tree", NOT_TRAVERSABLE, _R["tree"], (0, 70, 0)),
    SimClass(C.ROCK, "rock", NOT_TRAVERSABLE, _R["rubble"], (120, 110, 140)),
    SimClass(C.LOG, "log", NOT_TRAVERSABLE, _R["log"], (110, 50, 20)),
    SimClass(C.SKY, "sky", IGNORE, _R["sky"], (130, 190, 255)),
    SimClass(C.EGO, "ego", IGNORE, _R["void"], (255, 0, 255)),
    # Dark fallen leaves over firm ground: drivable, though it looks like mud.
    SimClass(C.LEAF_LITTER, "leaf_litter", TRAVERSABLE, _R["dirt"], (120, 80, 40)),
    # Knee-high, thin grass a Husky drives through (RELLIS-3D would call it grass).
    SimClass(C.SPARSE_GRASS, "sparse_grass", TRAVERSABLE, _R["grass"], (150, 210, 90)),
    # Loose broken rock: looks like gravel, stops a Husky (RELLIS-3D "rubble").
    SimClass(C.RUBBLE, "rubble", NOT_TRAVERSABLE, _R["rubble"], (100, 100, 110), 0.35),
)
assert [c.id for c in CLASSES] == list(range(len(CLASSES))), "class ids must be dense"

#: Materials painted into the terrain texture (everything else is an object, the sky or the ego).
GROUND = (
    C.DIRT_TRAIL,
    C.DIRT_ROAD,
    C.SHORT_GRASS,
    C.GRAVEL,
    C.MUD,
    C.WATER,
    C.TALL_GRASS,
    C.LEAF_LITTER,
    C.SPARSE_GRASS,
    C.RUBBLE,
)
OBSTACLES = (C.BUSH, C.TREE, C.ROCK, C.LOG)


def by_name(name: str) -> SimClass:
    """The class called ``name``; an unknown name lists the known ones."""
    for c in CLASSES:
        if c.name == name:
            return c
    raise KeyError(f"unknown sim class {name!r}; classes are {', '.join(c.name for c in CLASSES)}")


def lut(attribute: str, dtype: type = np.uint8) -> np.ndarray:
    """A lookup table indexed by class id, e.g. ``lut("traversable")[semantic]``."""
    return np.array([getattr(c, attribute) for c in CLASSES], dtype=dtype)


def traversable_of(semantic: np.ndarray) -> np.ndarray:
    """``/gt/traversable`` (1, 0 or 255) for a ``/gt/semantic`` image of the same shape."""
    return lut("traversable")[semantic]


def to_rellis(semantic: np.ndarray) -> np.ndarray:
    """RELLIS-3D label ids for a sim semantic image (uint8, same shape)."""
    return lut("rellis_id")[semantic]


def colourise(semantic: np.ndarray) -> np.ndarray:
    """An RGB overlay image ``(H, W, 3)`` of a semantic image."""
    return lut("colour")[semantic] if semantic.size else np.zeros((0, 0, 3), np.uint8)


def as_metadata() -> dict[str, object]:
    """The ontology as JSON-ready data, written into every recording."""
    return {
        "classes": {
            c.id: {"name": c.name, "traversable": c.traversable, "rellis_id": c.rellis_id}
            for c in CLASSES
        },
        "traversable_values": {
            "traversable": TRAVERSABLE,
            "not": NOT_TRAVERSABLE,
            "ignore": IGNORE,
        },
    }
