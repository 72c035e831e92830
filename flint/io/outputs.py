"""Checking an output location before a run opens anything, and naming write failures.

A run that cannot write its output should fail before it reads a frame, and a run that fails
for any reason before its first frame should leave nothing behind (an empty bag folder would
block the rerun with the same ``out=``). :func:`check_writable` finds the folder a path would be
made in and says what is wrong with it, creating nothing there but a probe it removes at once
(permission bits do not tell root, or a user on an NFS share that squashes root, whether the
folder takes new files).
:class:`OutputError` is what a write that fails on the way (a full disk) becomes.
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

from flint.core.errors import ConfigError, OutputError

__all__ = ["OutputError", "check_writable", "output_error"]


def _existing_ancestor(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if candidate.exists():
            return candidate
    return Path(path.anchor or ".")


def check_writable(path: str | Path, key: str, *, folder: bool = True) -> Path:
    """``path`` as an absolute path, after checking it can be made there (or, for an existing
    folder, filled): a probe folder is created there and removed.

    ``key`` is the option that set it (``out``, ``sink.mcap.path``), named in the error.
    ``folder``: the output is a folder, so an existing file there is refused. Raises
    :class:`~flint.core.errors.ConfigError` saying what is in the way.
    """
    target = Path(path).expanduser().absolute()
    if folder and target.exists() and not target.is_dir():
        raise ConfigError(
            f"{key}={path} is a file, not a folder: pass a folder to write into ({key}=<folder>)"
        )
    ancestor = _existing_ancestor(target if not target.exists() else target.parent)
    if not ancestor.is_dir():
        raise ConfigError(f"cannot write {key}={path}: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ConfigError(
            f"cannot write {key}={path}: this user may not create files in {ancestor}; "
            f"choose a writable folder ({key}=<folder>)"
        )
    where = target if folder and target.is_dir() else ancestor  # what the output is made in
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".flint-probe-", dir=where))
    except OSError as exc:
        choose = f"{key}=<folder>" if folder else f"{key}=<path in a writable folder>"
        raise ConfigError(
            f"cannot write {key}={path}: a folder cannot be created in {where} "
            f"({exc.strerror or exc}); choose another ({choose})"
        ) from exc
    return target


def output_error(path: str | Path, exc: OSError) -> OutputError:
    """The OutputError for a write to ``path`` that failed with ``exc``, naming the likely cause."""
    what = exc.strerror or str(exc)
    if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
        what += " (the disk or the file size limit is full: free space or choose another out=)"
    elif exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        what += " (choose a writable out=)"
    return OutputError(f"cannot write {path}: {what}")
