"""RELLIS-3D export from ``record``: overwrite, several sequences in one tree, refusals."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from flint.core.errors import ConfigError
from flint.io.rellis3d import Rellis3D, frame_name
from flint_sim.config import RecordConfig
from flint_sim.recorder import RecordStats, record

#: The camera runs at 10 Hz, so the n-th exported frame (rellis_every=1) is n * 0.1 s in.
FRAME_NS = 100_000_000


def _export(cfg: RecordConfig, tmp_path: Path, duration: float, **overrides) -> RecordStats:
    """Record ``duration`` s exporting every frame into ``tmp_path/Rellis-3D``."""
    options = {"out": str(tmp_path / "bag"), "rellis_out": str(tmp_path / "Rellis-3D")}
    return record(
        dataclasses.replace(cfg, duration=duration, rellis_every=1, **{**options, **overrides})
    )


def _stems(start_stamp_s: int, n: int) -> list[str]:
    return [frame_name(i, start_stamp_s * 1_000_000_000 + i * FRAME_NS) for i in range(n)]


def test_overwrite_export_holds_exactly_the_new_frames(tmp_path: Path, record_config) -> None:
    assert _export(record_config, tmp_path, 0.5).rellis_frames == 5
    stats = _export(record_config, tmp_path, 0.3, start_stamp_s=1_700_000_100, overwrite=True)
    assert stats.rellis_frames == 3
    data = Rellis3D(tmp_path / "Rellis-3D", split="test")
    assert [s.name for s in data] == _stems(1_700_000_100, 3)
    on_disk = sorted(p.stem for p in (tmp_path / "Rellis-3D/00000/pylon_camera_node").iterdir())
    assert on_disk == _stems(1_700_000_100, 3)


def test_two_sequences_share_one_tree(tmp_path: Path, record_config) -> None:
    _export(record_config, tmp_path, 0.3, out=str(tmp_path / "a"), rellis_sequence="00000")
    _export(
        record_config,
        tmp_path,
        0.2,
        out=str(tmp_path / "b"),
        rellis_sequence="00001",
        start_stamp_s=1_700_000_100,
    )
    data = Rellis3D(tmp_path / "Rellis-3D", split="test")
    assert [(s.sequence, s.name) for s in data] == [
        *(("00000", n) for n in _stems(1_700_000_000, 3)),
        *(("00001", n) for n in _stems(1_700_000_100, 2)),
    ]
    frames = list(Rellis3D(tmp_path / "Rellis-3D", split="test", sequences=["00001"]).frames())
    assert len(frames) == 2 and frames[0].ground_truth["rellis_id"].shape == (
        record_config.camera.height,
        record_config.camera.width,
    )


def test_refused_export_is_a_config_error_and_writes_no_bag(tmp_path: Path, record_config) -> None:
    _export(record_config, tmp_path, 0.2, out=str(tmp_path / "first"))
    listing = (tmp_path / "Rellis-3D" / "test.lst").read_text()
    with pytest.raises(ConfigError, match=r"already holds data; pass overwrite=true"):
        _export(record_config, tmp_path, 0.2, out=str(tmp_path / "second"))
    assert not (tmp_path / "second").exists()
    assert (tmp_path / "Rellis-3D" / "test.lst").read_text() == listing
    # nothing half-written blocks the rerun with another sequence
    rerun = _export(record_config, tmp_path, 0.2, out=str(tmp_path / "second"), rellis_sequence="1")
    assert rerun.rellis_frames == 2 and (tmp_path / "second" / "metadata.yaml").is_file()


@pytest.mark.parametrize("sequence", ["", "runs/a", "..", "a b"])
def test_bad_sequence_name_is_a_config_error(tmp_path: Path, record_config, sequence: str) -> None:
    with pytest.raises(ConfigError, match="sequence name"):
        _export(record_config, tmp_path, 0.2, rellis_sequence=sequence)
    assert not (tmp_path / "bag").exists() and not (tmp_path / "Rellis-3D").exists()
