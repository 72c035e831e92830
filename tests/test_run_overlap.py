"""``flint run overlap=auto`` (the default): the stages around the backbone go to other threads
where the backbone runs on OpenVINO, decided from the configuration, never by timing."""

from __future__ import annotations

import pytest

from flint.core.errors import ConfigError
from flint.plugins.commands import run as run_cmd
from flint.testing import FakeBackbone


def test_auto_keeps_an_eager_backbone_on_one_thread_of_work() -> None:
    overlap, why = run_cmd.overlap_for("auto", FakeBackbone())
    assert overlap is False and "eager" in why


def test_auto_overlaps_an_openvino_backbone_on_two_cpus(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(run_cmd, "runtime_of", lambda b: "openvino (from the compiled-model cache)")
    monkeypatch.setattr(run_cmd, "available_cpus", lambda: 2)
    assert run_cmd.overlap_for("auto", FakeBackbone()) == (
        True,
        "auto: the backbone runs on OpenVINO, 2 CPUs",
    )
    monkeypatch.setattr(run_cmd, "available_cpus", lambda: 1)
    assert run_cmd.overlap_for("auto", FakeBackbone()) == (False, "auto: one CPU")


@pytest.mark.parametrize(("value", "expected"), [(True, True), ("false", False), ("True", True)])
def test_an_explicit_choice_is_kept(value: object, expected: bool) -> None:
    assert run_cmd.overlap_for(value, FakeBackbone()) == (expected, "as asked")


def test_a_misspelled_choice_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="overlap must be auto, true or false, got 'ture'"):
        run_cmd.overlap_choice("ture")
