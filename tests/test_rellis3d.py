"""RELLIS-3D reader on a fixture written in the dataset's real on-disk layout, and the writer."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from flint.core.errors import ConfigError, SourceError
from flint.io.rellis3d import (
    RELLIS_IDS,
    Rellis3D,
    Rellis3DWriter,
    frame_name,
    stamp_of,
    traversability,
)

STEMS = ["frame000000-1581624652_750", "frame000001-1581624652_950"]
INTRINSICS = "2813.643275 2808.326079 969.285772 624.049972\n"  # as the dataset ships it


def _label(h: int, w: int) -> np.ndarray:
    lab = np.full((h, w), RELLIS_IDS["grass"], np.uint8)
    lab[: h // 3] = RELLIS_IDS["sky"]
    lab[-h // 3 :, : w // 2] = RELLIS_IDS["dirt"]
    lab[-h // 3 :, w // 2 :] = RELLIS_IDS["puddle"]
    return lab


@pytest.fixture
def rellis_root(tmp_path: Path) -> Path:
    """``Rellis-3D/00000`` with two annotated jpgs, one unannotated, intrinsics and test.lst."""
    root = tmp_path / "Rellis-3D"
    seq = root / "00000"
    (seq / "pylon_camera_node").mkdir(parents=True)
    (seq / "pylon_camera_node_label_id").mkdir()
    rng = np.random.default_rng(0)
    for stem in [*STEMS, "frame000002-1581624653_150"]:
        cv2.imwrite(
            str(seq / "pylon_camera_node" / f"{stem}.jpg"),
            rng.integers(0, 255, (60, 96, 3), np.uint8),
        )
    for stem in STEMS:
        cv2.imwrite(str(seq / "pylon_camera_node_label_id" / f"{stem}.png"), _label(60, 96))
    (seq / "camera_info.txt").write_text(INTRINSICS)
    (root / "test.lst").write_text(
        "".join(
            f"00000/pylon_camera_node/{s}.jpg 00000/pylon_camera_node_label_id/{s}.png\n"
            for s in STEMS
        )
    )
    return root


def test_reads_folders_images_labels_and_intrinsics(rellis_root: Path) -> None:
    data = Rellis3D(rellis_root)
    assert [s.name for s in data] == STEMS  # the unannotated image is skipped
    image, label = data.load(data.samples[0])
    assert image.shape == (60, 96, 3) and image.dtype == np.uint8
    np.testing.assert_array_equal(label, _label(60, 96))
    cam = data.camera(data.samples[0], 96, 60)
    assert cam.K[0, 0] == pytest.approx(2813.643275) and cam.K[1, 2] == pytest.approx(624.049972)


def test_unlabelled_images_are_kept_on_request(rellis_root: Path) -> None:
    data = Rellis3D(rellis_root, labelled_only=False)
    assert len(data) == 3 and data.samples[-1].label_path is None


def test_split_list_and_frames(rellis_root: Path) -> None:
    frames = list(Rellis3D(rellis_root, split="test").frames())
    assert len(frames) == 2
    f = frames[1]
    assert f.stamp_ns == 1581624652 * 10**9 + 950 * 10**6
    assert set(f.ground_truth) == {"rellis_id", "traversable"}
    trav = f.ground_truth["traversable"]
    assert trav[0, 0] == 255 and trav[-1, 0] == 1 and trav[-1, -1] == 0


def test_stamp_parsing_round_trips() -> None:
    name = frame_name(104, 1581624663_149_000_000)
    assert name == "frame000104-1581624663_149"
    assert stamp_of(name) == 1581624663_149_000_000
    assert stamp_of("not_a_frame") is None


def test_traversability_ignores_unknown_ids() -> None:
    assert traversability(np.array([[1, 3, 7, 19, 200]], np.uint8)).tolist() == [
        [1, 1, 255, 0, 255]
    ]


def test_missing_intrinsics_say_what_to_download(rellis_root: Path) -> None:
    (rellis_root / "00000" / "camera_info.txt").unlink()
    data = Rellis3D(rellis_root)
    with pytest.raises(SourceError, match="intrinsics"):
        next(iter(data.frames()))


def test_bad_intrinsics_and_mismatched_labels_are_errors(rellis_root: Path) -> None:
    (rellis_root / "00000" / "camera_info.txt").write_text("1 2 3\n")
    with pytest.raises(SourceError, match="fx fy cx cy"):
        next(iter(Rellis3D(rellis_root).frames()))
    label = rellis_root / "00000" / "pylon_camera_node_label_id" / f"{STEMS[0]}.png"
    cv2.imwrite(str(label), np.zeros((10, 10), np.uint8))
    data = Rellis3D(rellis_root)
    with pytest.raises(SourceError, match="label"):
        data.load(data.samples[0])


def test_missing_split_and_empty_root_are_errors(rellis_root: Path, tmp_path: Path) -> None:
    with pytest.raises(SourceError, match=r"train\.lst"):
        Rellis3D(rellis_root, split="train")
    (tmp_path / "empty").mkdir()
    with pytest.raises(SourceError, match="no RELLIS-3D images"):
        Rellis3D(tmp_path / "empty")


def test_writer_output_reads_back(tmp_path: Path) -> None:
    K = np.array([[100.0, 0, 47.5], [0, 100.0, 29.5], [0, 0, 1]])
    rng = np.random.default_rng(1)
    with Rellis3DWriter(tmp_path / "out", sequence="00007") as w:
        for i in range(3):
            w.write(
                rng.integers(0, 255, (60, 96, 3), np.uint8),
                _label(60, 96),
                1_700_000_000_000_000_000 + i * 10**8,
                K,
            )
    data = Rellis3D(tmp_path / "out", split="test")
    assert len(data) == 3 and data.samples[0].sequence == "00007"
    frame = next(iter(data.frames()))
    np.testing.assert_allclose(frame.camera.K, K)
    np.testing.assert_array_equal(frame.ground_truth["rellis_id"], _label(60, 96))
    assert (tmp_path / "out" / "00007" / "pylon_camera_node_label_color").is_dir()
    with pytest.raises(ConfigError, match="overwrite=true"):
        Rellis3DWriter(tmp_path / "out", sequence="00007")


K_SMALL = np.array([[100.0, 0, 47.5], [0, 100.0, 29.5], [0, 0, 1]])


def _write_sequence(root: Path, sequence: str, n: int, t0_s: int, **kw: bool) -> list[str]:
    """Write ``n`` frames 0.1 s apart starting at ``t0_s``; returns their stems."""
    rng = np.random.default_rng(n)
    with Rellis3DWriter(root, sequence=sequence, **kw) as w:
        return [
            w.write(
                rng.integers(0, 255, (60, 96, 3), np.uint8),
                _label(60, 96),
                t0_s * 10**9 + i * 10**8,
                K_SMALL,
            )
            for i in range(n)
        ]


def test_overwrite_replaces_the_sequence_and_keeps_other_sequences(tmp_path: Path) -> None:
    root = tmp_path / "out"
    _write_sequence(root, "00000", 5, 1_700_000_000)
    other = _write_sequence(root, "00001", 2, 1_700_000_100)
    new = _write_sequence(root, "00000", 3, 1_700_000_200, overwrite=True)
    data = Rellis3D(root, split="test")
    assert sorted((s.sequence, s.name) for s in data) == sorted(
        [("00000", n) for n in new] + [("00001", n) for n in other]
    )
    images = sorted(p.stem for p in (root / "00000" / "pylon_camera_node").iterdir())
    assert images == new  # the five old frames are gone from disk, not only from the list
    colour = root / "00000" / "pylon_camera_node_label_color"
    assert len(list(colour.iterdir())) == 3
    assert not list(root.glob("*.tmp")) and not list(root.glob(".*.tmp"))


def test_an_empty_overwrite_leaves_no_stale_frames(tmp_path: Path) -> None:
    root = tmp_path / "out"
    _write_sequence(root, "00000", 2, 1_700_000_000)
    _write_sequence(root, "00001", 1, 1_700_000_100)
    _write_sequence(root, "00000", 0, 1_700_000_200, overwrite=True)
    assert not (root / "00000").exists()
    assert [s.sequence for s in Rellis3D(root, split="test")] == ["00001"]


def test_refused_writer_touches_nothing(tmp_path: Path) -> None:
    root = tmp_path / "out"
    stems = _write_sequence(root, "00000", 2, 1_700_000_000)
    before = sorted(p.relative_to(root) for p in root.rglob("*"))
    listing = (root / "test.lst").read_text()
    with pytest.raises(ConfigError, match="already holds data"):
        Rellis3DWriter(root, sequence="00000")
    assert sorted(p.relative_to(root) for p in root.rglob("*")) == before
    assert (root / "test.lst").read_text() == listing
    assert [s.name for s in Rellis3D(root, split="test")] == stems


@pytest.mark.parametrize("sequence", ["", "a/b", "../00000", "..", "a\\b", "0 1"])
def test_bad_sequence_names_are_config_errors(tmp_path: Path, sequence: str) -> None:
    with pytest.raises(ConfigError, match="sequence name"):
        Rellis3DWriter(tmp_path / "out", sequence=sequence)
    assert not (tmp_path / "out").exists()


def test_intrinsics_changing_mid_sequence_is_a_config_error(tmp_path: Path) -> None:
    image, label = np.zeros((60, 96, 3), np.uint8), _label(60, 96)
    w = Rellis3DWriter(tmp_path / "out")
    w.write(image, label, 1_700_000_000 * 10**9, K_SMALL)
    with pytest.raises(ConfigError, match="one camera per sequence"):
        w.write(image, label, 1_700_000_001 * 10**9, K_SMALL * 2)
    with pytest.raises(ValueError, match="label shape"):  # a caller's bug, not a config error
        w.write(image, label[:10], 1_700_000_002 * 10**9, K_SMALL)


def test_a_corrupt_frame_raises_or_is_handed_to_skip_keeping_the_others_indices(
    tmp_path: Path,
) -> None:
    root = tmp_path / "out"
    _write_sequence(root, "00000", 4, 1_700_000_000)
    data = Rellis3D(root)
    data.samples[1].image_path.write_bytes(b"\xff\xd8 not a jpeg any more")
    with pytest.raises(SourceError, match="cannot decode image"):
        list(data.frames())
    left_out: list[tuple[str, str]] = []
    frames = list(data.frames(lambda s, e: left_out.append((s.image_path.name, str(e)))))
    assert [f.seq for f in frames] == [0, 2, 3]
    assert left_out == [(data.samples[1].image_path.name, left_out[0][1])]
    assert "cannot decode image" in left_out[0][1]


def test_zero_shot_leaves_a_corrupt_frame_out_and_lists_it(tmp_path: Path) -> None:
    import json

    from flint import cli
    from flint.core.heads import TraversabilityMLP
    from flint.io.checkpoint import HeadMetadata, save_head

    root = tmp_path / "rellis"
    _write_sequence(root, "00000", 4, 1_700_000_000)
    head = save_head(
        tmp_path / "h.safetensors",
        TraversabilityMLP(472),
        HeadMetadata("efficientnet_lite0", 472, "traj"),
    )
    corrupt = Rellis3D(root).samples[1].label_path
    assert corrupt is not None
    corrupt.write_bytes(b"not a png")
    out = tmp_path / "eval"
    args = ["backbone.input_size=[64,96]", "progress=false", "log_level=WARNING"]
    rc = cli.main(["eval", "zero-shot", f"heads=[{head}]", f"data={root}", f"out={out}", *args])
    assert rc == 0
    table = json.loads((out / "eval.json").read_text())["zero_shot"]
    assert table["frames"] == 3
    assert len(table["skipped_frames"]) == 1 and str(corrupt) in table["skipped_frames"][0]
