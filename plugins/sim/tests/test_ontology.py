"""The ontology is the contract between ground truth, physics and the RELLIS-3D export."""

from __future__ import annotations

import numpy as np
import pytest

from flint.io.rellis3d import RELLIS_IDS, RELLIS_TRAVERSABLE
from flint_sim.ontology import (
    CLASSES,
    IGNORE,
    NOT_TRAVERSABLE,
    TRAVERSABLE,
    by_name,
    to_rellis,
    traversable_of,
)


def test_ids_are_dense_and_stable() -> None:
    assert [c.id for c in CLASSES] == list(range(len(CLASSES)))
    assert by_name("dirt_trail").id == 1 and by_name("sky").id == 12


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("dirt_trail", TRAVERSABLE),
        ("dirt_road", TRAVERSABLE),
        ("short_grass", TRAVERSABLE),
        ("gravel", TRAVERSABLE),
        ("water", NOT_TRAVERSABLE),
        ("mud", NOT_TRAVERSABLE),
        ("tall_grass", NOT_TRAVERSABLE),
        ("bush", NOT_TRAVERSABLE),
        ("tree", NOT_TRAVERSABLE),
        ("rock", NOT_TRAVERSABLE),
        ("log", NOT_TRAVERSABLE),
        ("sky", IGNORE),
    ],
)
def test_husky_truth_table(name: str, expected: int) -> None:
    assert by_name(name).traversable == expected


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.name)
def test_rellis_mapping_agrees_with_the_truth_table(cls) -> None:
    assert cls.rellis_id in RELLIS_IDS.values()
    if cls.traversable != IGNORE:
        assert RELLIS_TRAVERSABLE[cls.rellis_id] == cls.traversable


def test_hazards_are_exactly_the_slow_ground() -> None:
    slow = {c.name for c in CLASSES if c.speed_factor < 1}
    assert slow == {"mud", "water", "tall_grass", "rubble"}


def test_lookup_tables_map_images() -> None:
    sem = np.array([[1, 6], [12, 9]], np.uint8)
    assert traversable_of(sem).tolist() == [[1, 0], [255, 0]]
    assert to_rellis(sem).tolist() == [
        [RELLIS_IDS["dirt"], RELLIS_IDS["puddle"]],
        [RELLIS_IDS["sky"], RELLIS_IDS["tree"]],
    ]


def test_unknown_class_lists_known_ones() -> None:
    with pytest.raises(KeyError, match="dirt_trail"):
        by_name("lava")
