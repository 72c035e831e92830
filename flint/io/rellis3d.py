"""RELLIS-3D on disk: read the real dataset's camera layout, and write data in the same layout.

The layout is the one the dataset ships (``Rellis-3D/<seq>/...``)::

    <root>/<seq>/pylon_camera_node/frame000000-1581624652_750.jpg      RGB images
    <root>/<seq>/pylon_camera_node_label_id/frame000000-1581624652_750.png   class ids (uint8)
    <root>/<seq>/pylon_camera_node_label_color/...png                  colour labels (optional)
    <root>/<seq>/camera_info.txt                                       "fx fy cx cy"
    <root>/{train,val,test}.lst                                        "image label" pairs

Reading and writing live together so that the exporter and the reader cannot disagree about
file names. Label ids follow the RELLIS-3D ontology (``RELLIS_IDS``).
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from flint.core.errors import ConfigError, SourceError
from flint.core.types import CameraModel, Frame

IMAGE_DIR = "pylon_camera_node"
LABEL_ID_DIR = "pylon_camera_node_label_id"
LABEL_COLOUR_DIR = "pylon_camera_node_label_color"
INTRINSICS_FILE = "camera_info.txt"
SPLITS = ("train", "val", "test")

#: The RELLIS-3D ontology (``ontology.yaml`` of the dataset): name -> label id.
RELLIS_IDS: dict[str, int] = {
    "void": 0, "dirt": 1, "grass": 3, "tree": 4, "pole": 5, "water": 6, "sky": 7, "vehicle": 8,
    "object": 9, "asphalt": 10, "building": 12, "log": 15, "person": 17, "fence": 18, "bush": 19,
    "concrete": 23, "barrier": 27, "puddle": 31, "mud": 33, "rubble": 34,
}  # fmt: skip

#: The dataset's colour labels (RGB) per id.
RELLIS_COLOURS: dict[int, tuple[int, int, int]] = {
    0: (0, 0, 0), 1: (108, 64, 20), 3: (0, 102, 0), 4: (0, 255, 0), 5: (0, 153, 153),
    6: (0, 128, 255), 7: (0, 0, 255), 8: (255, 255, 0), 9: (255, 0, 127), 10: (64, 64, 64),
    12: (255, 0, 0), 15: (102, 0, 0), 17: (204, 153, 255), 18: (102, 0, 204), 19: (255, 153, 204),
    23: (170, 170, 170), 27: (41, 121, 255), 31: (134, 255, 239), 33: (99, 66, 34),
    34: (110, 22, 138),
}  # fmt: skip

#: Traversability of each id for a Husky-sized UGV: 1 drivable, 0 not, 255 ignored (void, sky).
RELLIS_TRAVERSABLE: dict[int, int] = {
    **{i: 0 for i in RELLIS_IDS.values()},
    **{RELLIS_IDS[n]: 1 for n in ("dirt", "grass", "asphalt", "concrete")},
    **{RELLIS_IDS[n]: 255 for n in ("void", "sky")},
}

_STAMP = re.compile(r"^frame(\d+)-(\d+)_(\d+)$")


def traversability(label_ids: np.ndarray) -> np.ndarray:
    """1 / 0 / 255 traversability per pixel of a RELLIS-3D id image; unknown ids are ignored."""
    table = np.full(256, 255, np.uint8)
    for rid, t in RELLIS_TRAVERSABLE.items():
        table[rid] = t
    return table[label_ids]


def colourise(label_ids: np.ndarray) -> np.ndarray:
    """The dataset's colour-label rendering ``(H, W, 3)`` RGB of an id image."""
    table = np.zeros((256, 3), np.uint8)
    for rid, rgb in RELLIS_COLOURS.items():
        table[rid] = rgb
    return table[label_ids]


def frame_name(index: int, stamp_ns: int) -> str:
    """RELLIS-3D's file stem: ``frame000104-1581624663_149`` (index, seconds, milliseconds)."""
    sec, rem = divmod(int(stamp_ns), 1_000_000_000)
    return f"frame{index:06d}-{sec}_{rem // 1_000_000:03d}"


def check_sequence_name(sequence: str) -> None:
    """Raise ConfigError unless ``sequence`` is a plain folder name usable in a split list."""
    bad = (
        not sequence
        or sequence in (".", "..")
        or "/" in sequence
        or "\\" in sequence
        or any(c.isspace() for c in sequence)
    )
    if bad:
        raise ConfigError(
            f"RELLIS-3D sequence name {sequence!r} must be a plain folder name such as "
            "'00000' (non-empty, no path separators or spaces)"
        )


def stamp_of(name: str) -> int | None:
    """The capture time (ns) encoded in a RELLIS-3D file stem, or None if it has none."""
    m = _STAMP.match(name)
    if m is None:
        return None
    return int(m.group(2)) * 1_000_000_000 + int(m.group(3)) * 1_000_000


@dataclass(frozen=True)
class RellisSample:
    """One image of a sequence and, when annotated, its id label."""

    sequence: str
    name: str
    image_path: Path
    label_path: Path | None

    @property
    def stamp_ns(self) -> int | None:
        return stamp_of(self.name)


def read_intrinsics(path: Path, width: int, height: int) -> CameraModel:
    """A camera from RELLIS-3D's ``camera_info.txt`` ("fx fy cx cy") and the image size."""
    try:
        values = [float(v) for v in path.read_text().split()]
    except (OSError, ValueError) as exc:
        raise SourceError(f"cannot read RELLIS-3D intrinsics {path}: {exc}") from exc
    if len(values) != 4:
        raise SourceError(
            f"{path} must hold four numbers 'fx fy cx cy' as RELLIS-3D ships them, "
            f"found {len(values)}"
        )
    fx, fy, cx, cy = values
    return CameraModel(np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]), width, height)


def read_rgb(path: Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise SourceError(f"cannot decode image {path}")
    return np.ascontiguousarray(bgr[:, :, ::-1])


def read_label_ids(path: Path) -> np.ndarray:
    ids = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if ids is None or ids.ndim != 2:
        raise SourceError(f"{path} is not a single-channel id label PNG")
    return ids.astype(np.uint8, copy=False)


#: The optical-to-base rotation used when a dataset has no camera-to-base calibration.
OPTICAL_TO_BASE = np.array(
    [[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1]], dtype=np.float64
)


class Rellis3D:
    """The camera part of a RELLIS-3D tree: samples, intrinsics, images and id labels.

    ``split`` names a split list (``"test"`` reads ``<root>/test.lst``) or is None for every
    image of the chosen ``sequences``. With ``labelled_only`` only annotated images are kept.
    RELLIS-3D has no camera-to-base calibration, so frames carry ``T_base_camera`` (default:
    the bare optical-to-base rotation).
    """

    def __init__(
        self,
        root: str | Path,
        *,
        sequences: Sequence[str] | None = None,
        split: str | None = None,
        labelled_only: bool = True,
        T_base_camera: np.ndarray = OPTICAL_TO_BASE,
    ) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise SourceError(f"RELLIS-3D root {self.root} does not exist")
        self.T_base_camera = T_base_camera
        samples = self._from_split(split) if split else self._from_folders(sequences)
        if sequences is not None:
            samples = [s for s in samples if s.sequence in sequences]
        if labelled_only:
            samples = [s for s in samples if s.label_path is not None]
        if not samples:
            raise SourceError(
                f"no RELLIS-3D images found under {self.root} (split={split}, "
                f"sequences={sequences}); expected <seq>/{IMAGE_DIR}/frame*.jpg"
            )
        self.samples = samples
        self._cameras: dict[str, CameraModel] = {}

    def _from_folders(self, sequences: Sequence[str] | None) -> list[RellisSample]:
        seqs = sequences or sorted(p.name for p in self.root.iterdir() if (p / IMAGE_DIR).is_dir())
        out = []
        for seq in seqs:
            image_dir = self.root / seq / IMAGE_DIR
            if not image_dir.is_dir():
                raise SourceError(f"sequence {seq} has no {IMAGE_DIR}/ folder under {self.root}")
            images = (p for p in image_dir.glob("frame*") if p.suffix in (".jpg", ".png"))
            for img in sorted(images):
                label = self.root / seq / LABEL_ID_DIR / f"{img.stem}.png"
                out.append(RellisSample(seq, img.stem, img, label if label.is_file() else None))
        return out

    def _from_split(self, split: str) -> list[RellisSample]:
        path = Path(split) if split.endswith(".lst") else self.root / f"{split}.lst"
        if not path.is_file():
            raise SourceError(
                f"split list {path} not found; RELLIS-3D ships {', '.join(s + '.lst' for s in SPLITS)}"
            )
        out = []
        for n, line in enumerate(path.read_text().splitlines(), 1):
            parts = line.split()
            if not parts:
                continue
            if len(parts) > 2:
                raise SourceError(f"{path}:{n}: expected 'image [label]', got {line!r}")
            img = self.root / parts[0]
            label = self.root / parts[1] if len(parts) == 2 else None
            out.append(RellisSample(Path(parts[0]).parts[0], img.stem, img, label))
        return out

    def __len__(self) -> int:
        return len(self.samples)

    def __iter__(self) -> Iterator[RellisSample]:
        return iter(self.samples)

    def camera(self, sample: RellisSample, width: int, height: int) -> CameraModel:
        """The sequence's intrinsics, from ``<seq>/camera_info.txt`` or ``<root>/camera_info.txt``."""
        if sample.sequence not in self._cameras:
            for path in (
                self.root / sample.sequence / INTRINSICS_FILE,
                self.root / INTRINSICS_FILE,
            ):
                if path.is_file():
                    self._cameras[sample.sequence] = read_intrinsics(path, width, height)
                    break
            else:
                raise SourceError(
                    f"no {INTRINSICS_FILE} for sequence {sample.sequence} under {self.root}; "
                    "download RELLIS-3D's camera intrinsics and unpack them into the tree"
                )
        cam = self._cameras[sample.sequence]
        return cam if (cam.width, cam.height) == (width, height) else cam.scaled(width, height)

    def load(self, sample: RellisSample) -> tuple[np.ndarray, np.ndarray | None]:
        """The RGB image ``(H, W, 3)`` uint8 and id label ``(H, W)`` uint8 (None if unlabelled)."""
        image = read_rgb(sample.image_path)
        if sample.label_path is None:
            return image, None
        label = read_label_ids(sample.label_path)
        if label.shape != image.shape[:2]:
            raise SourceError(
                f"label {sample.label_path} is {label.shape[1]}x{label.shape[0]} but its image "
                f"is {image.shape[1]}x{image.shape[0]}"
            )
        return image, label

    def frames(
        self, skip: Callable[[RellisSample, SourceError], None] | None = None
    ) -> Iterator[Frame]:
        """Frames with ``ground_truth`` ``"rellis_id"`` and ``"traversable"`` where labelled;
        ``seq`` is the sample's index. A sample that cannot be read raises SourceError, or with
        ``skip`` is handed to it and left out."""
        for seq_index, sample in enumerate(self.samples):
            try:
                image, label = self.load(sample)
            except SourceError as exc:
                if skip is None:
                    raise
                skip(sample, exc)
                continue
            gt = {} if label is None else {"rellis_id": label, "traversable": traversability(label)}
            yield Frame(
                stamp_ns=sample.stamp_ns or 0,
                image=image,
                camera=self.camera(sample, image.shape[1], image.shape[0]),
                T_base_camera=self.T_base_camera,
                frame_id=IMAGE_DIR,
                seq=seq_index,
                ground_truth=gt,
            )


class Rellis3DWriter:
    """Writes images and id labels into one sequence of a RELLIS-3D tree, plus its intrinsics.

    ``close`` writes ``camera_info.txt`` and replaces the sequence's pairs in ``<split>.lst``
    (other sequences' pairs stay), so several sequences can share one tree and a held-out set
    written here reads back with ``Rellis3D(root, split=split)``.

    The constructor only checks: a sequence that already holds data is refused unless
    ``overwrite``, before anything is touched. With ``overwrite`` the old sequence's camera files
    and its split-list entries are removed when the first frame is written (or at ``close``), so
    the tree then holds exactly the new frames.
    """

    def __init__(
        self,
        root: str | Path,
        *,
        sequence: str = "00000",
        split: str = "test",
        jpeg_quality: int = 95,
        overwrite: bool = False,
    ) -> None:
        check_sequence_name(sequence)
        self.root, self.sequence, self.split = Path(root), sequence, split
        self.jpeg_quality = jpeg_quality
        self.overwrite = overwrite
        seq_dir = self.root / sequence
        if seq_dir.exists() and any(seq_dir.iterdir()) and not overwrite:
            raise ConfigError(
                f"RELLIS-3D sequence {seq_dir} already holds data; pass overwrite=true to "
                "replace it, or another sequence (rellis_sequence=) or root (rellis_out=)"
            )
        self._lines: list[str] = []
        self._K: np.ndarray | None = None
        self._prepared = False

    def _prepare(self) -> None:
        """Clear the old sequence (with ``overwrite``) and create its folders, once."""
        if self._prepared:
            return
        self._prepared = True
        if self.overwrite:
            self._clear()
        for sub in (IMAGE_DIR, LABEL_ID_DIR, LABEL_COLOUR_DIR):
            (self.root / self.sequence / sub).mkdir(parents=True, exist_ok=True)

    def _clear(self) -> None:
        """Remove what this writer writes for the sequence: camera files and split-list pairs."""
        seq_dir = self.root / self.sequence
        for sub in (IMAGE_DIR, LABEL_ID_DIR, LABEL_COLOUR_DIR):
            if (seq_dir / sub).is_dir():
                shutil.rmtree(seq_dir / sub)
        (seq_dir / INTRINSICS_FILE).unlink(missing_ok=True)
        if seq_dir.is_dir() and not any(seq_dir.iterdir()):
            seq_dir.rmdir()
        for split in dict.fromkeys((*SPLITS, self.split)):
            if (self.root / f"{split}.lst").is_file():
                self._write_split(split, [])

    def _write_split(self, split: str, lines: list[str]) -> None:
        """Replace the sequence's pairs in ``<split>.lst`` by ``lines``, atomically."""
        path = self.root / f"{split}.lst"
        kept = []
        if path.is_file():
            kept = [
                line
                for line in path.read_text().splitlines()
                if line.split() and Path(line.split()[0]).parts[0] != self.sequence
            ]
        self.root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{split}.", suffix=".lst.tmp", dir=self.root)
        try:
            with os.fdopen(fd, "w") as f:
                f.writelines(line + "\n" for line in [*kept, *lines])
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def write(self, image: np.ndarray, label_ids: np.ndarray, stamp_ns: int, K: np.ndarray) -> str:
        """Store one RGB image ``(H, W, 3)`` and its RELLIS id label ``(H, W)``; returns the stem."""
        if label_ids.shape != image.shape[:2]:
            raise ValueError(
                f"label shape {label_ids.shape} does not match image {image.shape[:2]}"
            )
        if self._K is not None and not np.allclose(self._K, K):
            raise ConfigError(
                f"the camera intrinsics changed mid-sequence in {self.root / self.sequence}; "
                "RELLIS-3D stores one camera per sequence: export each camera setting to its "
                "own sequence"
            )
        self._prepare()
        self._K = np.asarray(K, dtype=np.float64)
        name = frame_name(len(self._lines), stamp_ns)
        seq_dir = self.root / self.sequence
        params = [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality]
        cv2.imwrite(str(seq_dir / IMAGE_DIR / f"{name}.jpg"), image[:, :, ::-1], params)
        cv2.imwrite(str(seq_dir / LABEL_ID_DIR / f"{name}.png"), label_ids.astype(np.uint8))
        colour = colourise(label_ids)[:, :, ::-1]
        cv2.imwrite(str(seq_dir / LABEL_COLOUR_DIR / f"{name}.png"), colour)
        self._lines.append(
            f"{self.sequence}/{IMAGE_DIR}/{name}.jpg {self.sequence}/{LABEL_ID_DIR}/{name}.png"
        )
        return name

    def close(self) -> None:
        """Write the intrinsics and replace the sequence's split-list entries by the new ones."""
        if self._K is None:
            if self.overwrite and not self._prepared:
                self._clear()  # an empty re-export leaves no stale frames behind
            return
        K = self._K
        (self.root / self.sequence / INTRINSICS_FILE).write_text(
            f"{K[0, 0]:.6f} {K[1, 1]:.6f} {K[0, 2]:.6f} {K[1, 2]:.6f}\n"
        )
        self._write_split(self.split, self._lines)

    def __enter__(self) -> Rellis3DWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
