"""Head checkpoints: one ``.safetensors`` file whose header carries FLINT's JSON metadata.

Weights are tensors only and the metadata is JSON, so loading a file a user hands in never
unpickles anything. The metadata says which backbone and feature dim the head needs.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from flint import __version__
from flint.core.errors import CheckpointError, OutputError
from flint.core.heads import MLPHead, TraversabilityMLP
from flint.io.outputs import output_error

FORMAT = "flint-head/1"
_META_KEY = "flint"


@dataclass
class HeadMetadata:
    """What a head was trained on; stored as JSON in the safetensors header."""

    backbone_id: str
    feature_dim: int
    strategy: str
    hidden_dim: int = 512
    training: dict[str, Any] = field(default_factory=dict)
    dataset_fingerprint: str = ""
    flint_version: str = __version__
    format: str = FORMAT


def save_head(path: str | Path, mlp: TraversabilityMLP, meta: HeadMetadata) -> Path:
    """Write ``mlp``'s weights and ``meta`` to ``path`` (a ``.safetensors`` file)."""
    path = Path(path)
    tensors = {k: v.detach().contiguous().cpu() for k, v in mlp.state_dict().items()}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        save_file(
            tensors, str(path), metadata={_META_KEY: json.dumps(asdict(meta), sort_keys=True)}
        )
    except OSError as exc:
        raise output_error(path, exc) from exc
    except SafetensorError as exc:  # its own I/O errors (it writes a temporary file, then renames)
        raise OutputError(f"cannot write {path}: {exc}") from exc
    return path


def read_metadata(path: str | Path) -> HeadMetadata:
    """The metadata of a head checkpoint, without loading its weights."""
    path = _existing(path)
    try:
        with safe_open(str(path), framework="pt") as f:
            raw = (f.metadata() or {}).get(_META_KEY)
    except (SafetensorError, OSError) as exc:
        raise CheckpointError(_not_safetensors(path, exc)) from exc
    if raw is None:
        raise CheckpointError(
            f"{path} is a safetensors file but not a FLINT head (no '{_META_KEY}' metadata)"
        )
    try:
        return HeadMetadata(**json.loads(raw))
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: unreadable FLINT metadata ({exc})") from exc


def load_head(
    path: str | Path, *, backbone_id: str | None = None, feature_dim: int | None = None
) -> MLPHead:
    """Load a head; if ``backbone_id``/``feature_dim`` are given they must match the checkpoint."""
    path = _existing(path)
    meta = read_metadata(path)
    check_compatible(meta, path, backbone_id=backbone_id, feature_dim=feature_dim)
    mlp = TraversabilityMLP(meta.feature_dim, meta.hidden_dim)
    with safe_open(str(path), framework="pt") as f:
        state = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 (safe_open is not a dict)
    try:
        mlp.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise CheckpointError(
            f"{path}: weights do not match the metadata's MLP shape: {exc}"
        ) from exc
    for p in mlp.parameters():
        p.requires_grad_(False)
    return MLPHead(mlp, backbone_id=meta.backbone_id, strategy=meta.strategy, metadata=asdict(meta))


def check_compatible(
    meta: HeadMetadata, path: Path | str, *, backbone_id: str | None, feature_dim: int | None
) -> None:
    """Refuse a head trained on other features, saying which backbone it needs."""
    if backbone_id is not None and meta.backbone_id != backbone_id:
        raise CheckpointError(
            f"head {path} (strategy {meta.strategy}) was trained on backbone {meta.backbone_id}, "
            f"not {backbone_id}: pass backbone={meta.backbone_id} or retrain the head on {backbone_id}"
        )
    if feature_dim is not None and meta.feature_dim != feature_dim:
        raise CheckpointError(
            f"head {path} expects {meta.feature_dim}-d features but backbone {backbone_id} gives "
            f"{feature_dim}-d: use the backbone configuration it was trained with"
        )


def file_fingerprint(path: str | Path) -> str:
    """sha256 of a file's bytes, for dataset and checkpoint provenance."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _existing(path: str | Path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(
            f"no head checkpoint at {path}: pass the path of a trained head (.safetensors), "
            "e.g. head.<name>.checkpoint=/path/to/head.safetensors"
        )
    return path


def _not_safetensors(path: Path, exc: Exception) -> str:
    with open(path, "rb") as f:
        magic = f.read(4)
    kind = (
        "a PyTorch pickle/zip file"
        if magic[:2] in (b"PK", b"\x80\x02")
        else "not a safetensors file"
    )
    return (
        f"{path} is {kind} ({exc}). FLINT loads heads only from safetensors and never unpickles "
        "files; convert it with safetensors.torch.save_file or retrain the head"
    )
