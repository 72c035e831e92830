"""Files ``flint label`` writes: safetensors tensors with string metadata, written atomically.

A file appears under its final name only complete (written to a temporary name in the same
folder, then renamed), so an interrupted run never leaves a half file that a resume would trust.
The metadata is one JSON string under the key ``flint`` (safetensors writes several keys in an
order that changes from process to process), so the same tensors and metadata give the same
bytes, which is what lets a resumed run be checked against a clean one.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from flint.core.errors import CheckpointError, ConfigError

META_KEY = "flint"
"""The one safetensors metadata key FLINT writes (a JSON object)."""

FORMAT = "flint-labels/1"
"""Written into every file's metadata; bumped when the layout changes."""


def fingerprint(*parts: Any) -> str:
    """A stable short hash of JSON-able parts (configs, names, other fingerprints)."""
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def write_atomic(path: Path, tensors: dict[str, torch.Tensor], metadata: dict[str, str]) -> None:
    """Write ``tensors`` with ``metadata`` to ``path`` (folders made), atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        header = json.dumps({"format": FORMAT, **metadata}, sort_keys=True)
        save_file({k: v.contiguous() for k, v in tensors.items()}, str(tmp), {META_KEY: header})
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON to ``path``, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def read_json(path: Path, remedy: str) -> Any:
    """The JSON in ``path``; a ConfigError naming the file and ``remedy`` (what to rerun) when
    it cannot be read or parsed (a truncated copy, an edit gone wrong)."""
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"{path} is not readable JSON ({exc}); {remedy}") from exc


def read_metadata(path: Path) -> dict[str, str] | None:
    """The metadata of a file written by :func:`write_atomic`; None when absent or unreadable."""
    if not path.is_file():
        return None
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = _decode(f.metadata())
    except (SafetensorError, OSError):
        return None
    return meta if meta.get("format") == FORMAT else None


def _decode(raw: dict[str, str] | None) -> dict[str, str]:
    try:
        meta = json.loads((raw or {}).get(META_KEY, "{}"))
    except ValueError:
        return {}
    return meta if isinstance(meta, dict) else {}


def read_tensors(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """Every tensor and the metadata of a file written by :func:`write_atomic`."""
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = _decode(f.metadata())
            tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 - safe_open API
    except (SafetensorError, OSError) as exc:
        raise CheckpointError(f"{path} is not a readable FLINT label file: {exc}") from exc
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"{path} was not written by flint label ({FORMAT})")
    return tensors, meta


def read_tensor(path: Path, name: str) -> torch.Tensor:
    """One tensor of a file written by :func:`write_atomic` (the others are not read)."""
    try:
        with safe_open(str(path), framework="pt") as f:
            return f.get_tensor(name)
    except (SafetensorError, OSError) as exc:
        raise CheckpointError(f"{path} has no readable tensor {name!r}: {exc}") from exc
