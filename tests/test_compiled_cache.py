"""Compiled backbones cached on disk: a second build imports the entry; a truncated, corrupt or
other-version entry is rebuilt; a folder that cannot be written runs without caching and says
so; ``backbone.runtime=auto`` picks from the CPU's instruction sets."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from flint.plugins.backbones import runtime as rt
from flint.plugins.backbones.cache import CacheKey, CompiledCache, cache_dir, weights_hash

KEY = CacheKey({"model": "m", "input": [1, 3, 32, 32]}, {"openvino": "1.0"})


def _stored(tmp_path: Path, blob: bytes = b"compiled bytes") -> tuple[CompiledCache, Path]:
    cache = CompiledCache(tmp_path)
    assert cache.store(KEY, blob)
    path = cache.path(KEY)
    assert path is not None and path.is_file()
    return cache, path


def test_an_entry_reads_back(tmp_path: Path) -> None:
    cache, _ = _stored(tmp_path)
    assert cache.load(KEY) == b"compiled bytes"
    assert not list(tmp_path.glob(".tmp-*"))  # the temporary file was renamed into place


@pytest.mark.parametrize(
    "damage",
    [
        lambda data: data[: len(data) - 3],  # truncated blob
        lambda data: data[:20],  # truncated header
        lambda data: data[:-1] + bytes([data[-1] ^ 0xFF]),  # one corrupt byte
        lambda data: b"garbage",
    ],
)
def test_a_damaged_entry_is_not_trusted(tmp_path: Path, damage, caplog) -> None:  # type: ignore[no-untyped-def]
    cache, path = _stored(tmp_path)
    path.write_bytes(damage(path.read_bytes()))
    assert cache.load(KEY) is None
    assert "rebuilding" in caplog.text


def test_an_entry_of_another_runtime_version_is_stale(tmp_path: Path, caplog) -> None:  # type: ignore[no-untyped-def]
    cache, path = _stored(tmp_path)
    newer = CacheKey(KEY.fields, {"openvino": "2.0"})
    assert cache.path(newer) == path  # same place: rebuilt in place, not piled up
    assert cache.load(newer) is None
    assert "stale" in caplog.text and "openvino='1.0'" in caplog.text


def test_a_write_cut_short_keeps_the_old_entry(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    cache, _ = _stored(tmp_path, b"old")

    def killed(*_: object) -> None:
        raise KeyboardInterrupt  # the process dies between writing and renaming

    monkeypatch.setattr(os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        cache.store(KEY, b"new")
    monkeypatch.undo()
    assert cache.load(KEY) == b"old"
    assert not list(tmp_path.glob(".tmp-*"))


def test_a_folder_that_cannot_be_written_runs_without_caching(tmp_path: Path, caplog) -> None:  # type: ignore[no-untyped-def]
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    cache = CompiledCache(blocker / "cache")  # cannot be created, even by root
    assert cache.load(KEY) is None
    assert not cache.store(KEY, b"x")
    assert "not writable" in cache.note and "running without caching" in caplog.text


def test_the_cache_folder_is_read_when_used(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv("FLINT_CACHE_DIR", str(tmp_path))
    assert cache_dir() == tmp_path
    monkeypatch.setenv("FLINT_CACHE_DIR", "none")
    assert cache_dir() is None
    monkeypatch.delenv("FLINT_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_dir() == tmp_path / "flint" / "compiled"


def test_the_weights_hash_changes_with_any_weight() -> None:
    net = torch.nn.Conv2d(3, 4, 1).to(memory_format=torch.channels_last)
    before = weights_hash(net)
    with torch.no_grad():
        net.weight[0, 0, 0, 0] += 1e-3
    assert weights_hash(net) != before


def _efficientnet() -> object:
    from flint.plugins.backbones.efficientnet import EfficientNetLite0

    return EfficientNetLite0(EfficientNetLite0.Config(input_size=[32, 32], runtime="eager"))


def test_a_second_build_reads_the_compiled_model_from_the_cache(
    tmp_path: Path, monkeypatch
) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip("openvino", reason="the compiled-model cache is OpenVINO's")
    monkeypatch.setenv("FLINT_CACHE_DIR", str(tmp_path))
    backbone = _efficientnet()
    first = rt.accelerate(backbone, "openvino")  # type: ignore[arg-type]
    assert rt.runtime_of(first) == "openvino (compiled, cached for the next run)"
    second = rt.accelerate(backbone, "openvino")  # type: ignore[arg-type]
    assert rt.runtime_of(second) == "openvino (from the compiled-model cache)"
    image = [np.full((40, 40, 3), 90, np.uint8)]
    assert torch.equal(first.extract(image).features, second.extract(image).features)
    (entry,) = tmp_path.glob("*.blob")
    entry.write_bytes(entry.read_bytes()[:-100])  # truncated: rebuilt, not trusted
    third = rt.accelerate(backbone, "openvino")  # type: ignore[arg-type]
    assert rt.runtime_of(third) == "openvino (compiled, cached for the next run)"


def test_auto_picks_openvino_bf16_only_with_bf16_units(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(rt, "_installed", lambda module: True)
    monkeypatch.setattr(rt, "_openvino_capabilities", lambda: ["FP32", "BF16", "INT8"])
    monkeypatch.setattr(rt, "bf16_is_fast", lambda: True)
    assert rt.auto_runtime()[0] == "openvino_bf16"
    monkeypatch.setattr(rt, "bf16_is_fast", lambda: False)
    name, why = rt.auto_runtime()
    assert name == "openvino" and "no bf16 matrix units" in why


def test_auto_keeps_fp32_for_a_backbone_whose_bf16_features_fail(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(rt, "_installed", lambda module: True)
    monkeypatch.setattr(rt, "_openvino_capabilities", lambda: ["FP32", "BF16"])
    monkeypatch.setattr(rt, "bf16_is_fast", lambda: True)
    fp32_only = type("Fp32Only", (), {"name": "fp32_only", "fast_precisions": ("fp32",)})()
    name, why = rt.auto_runtime(fp32_only)  # type: ignore[arg-type]
    assert name == "openvino" and "fail the cosine check" in why


def test_auto_runs_efficientnet_in_bf16_only_where_openvino_keeps_its_first_layers(
    monkeypatch,
) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(rt, "_openvino_capabilities", lambda: ["FP32", "BF16"])
    monkeypatch.setattr(rt, "bf16_is_fast", lambda: True)
    monkeypatch.setattr(rt, "_installed", lambda module: True)
    assert rt.auto_runtime(_efficientnet())[0] == "openvino_bf16"  # type: ignore[arg-type]
    monkeypatch.setattr(rt, "_installed", lambda module: False)  # torch autocast cannot keep them
    name, why = rt.auto_runtime(_efficientnet())  # type: ignore[arg-type]
    assert name == "eager" and "needs OpenVINO" in why


def test_auto_without_openvino_says_how_to_get_it(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(rt, "_installed", lambda module: False)
    monkeypatch.setattr(rt, "bf16_is_fast", lambda: False)
    name, why = rt.auto_runtime()
    assert name == "eager" and "pip install" in why
    monkeypatch.setattr(rt, "bf16_is_fast", lambda: True)
    assert rt.auto_runtime()[0] == "torch_bf16"


def test_auto_falls_back_to_eager_when_its_pick_cannot_build(monkeypatch, caplog) -> None:  # type: ignore[no-untyped-def]
    from dataclasses import replace

    def broken(*_: object) -> object:
        raise RuntimeError("no such kernel")

    monkeypatch.setattr(rt, "auto_runtime", lambda backbone=None: ("openvino", "test"))
    monkeypatch.setitem(rt.RUNTIMES, "openvino", replace(rt.RUNTIMES["openvino"], build=broken))
    backbone = _efficientnet()
    assert rt.accelerate(backbone, "auto") is backbone  # type: ignore[arg-type]
    assert "running eager" in caplog.text
    assert rt.runtime_of(backbone) == "eager"  # type: ignore[arg-type]
