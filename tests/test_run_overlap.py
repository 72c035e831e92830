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


def test_a_prefetched_input_stays_with_its_own_frame() -> None:
    """The prefetcher keeps a frame's input by the frame's id; it holds the frame too, so a frame
    read but never asked for (dropped by its caller) cannot be freed and its id handed to another
    frame, which would then get its input."""
    import gc
    import weakref
    from collections.abc import Iterator

    import torch

    from flint.core.overlap import Prefetcher
    from flint.core.timing import StageTimer
    from flint.core.types import Frame
    from flint.testing import ListFrameSource, make_frame

    class Fresh(ListFrameSource):  # makes each frame as it is read and keeps none
        def frames(self) -> Iterator[Frame]:
            for i in range(3):
                yield make_frame(i, seed=i)

    source = Fresh([])
    reader = Prefetcher(
        source, StageTimer(), 2, lambda f: torch.from_numpy(f.image.astype("float32"))[None]
    )
    try:
        first = reader.next()
        alive = weakref.ref(first)
        del first  # read, never asked for
        gc.collect()
        assert alive() is not None, "the waiting input keeps its frame"
        second = reader.next()
        assert second is not None
        ready = reader.prepared([second])
        assert ready is not None
        assert torch.equal(ready[0], torch.from_numpy(second.image.astype("float32")))
        assert reader.prepared([second]) is None, "an input is handed out once"
        assert reader.prepared([make_frame(9)]) is None, "a frame never read has none"
    finally:
        reader.close()
