"""Executors: where the tasks of ``flint label`` and ``flint eval`` run (``executor=local|ray``).

A command splits its job into tasks of small arguments (:mod:`flint.executor.base`) and hands
them to the executor its config selects: ``local`` (the default: in this process, in order) or
``ray`` (on a Ray cluster; the optional extra ``flint[ray]``, imported only when chosen). Both
give the same results; the cluster only gives them sooner.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from flint.core.errors import ConfigError
from flint.executor.base import Executor, Outcome, Task, Work, run_task
from flint.executor.local import LocalExecutor, LocalOptions
from flint.executor.progress import JobProgress
from flint.executor.ray import RayExecutor, RayOptions

__all__ = [
    "EXECUTORS",
    "Executor",
    "JobProgress",
    "LocalExecutor",
    "LocalOptions",
    "Outcome",
    "RayExecutor",
    "RayOptions",
    "Task",
    "Work",
    "build_executor",
    "run_task",
]

EXECUTORS: dict[str, type[Executor]] = {"local": LocalExecutor, "ray": RayExecutor}
"""The options of the ``executor`` config group (their dataclasses are stored by
:mod:`flint.config`); ``ray`` imports Ray only when it is built."""


def build_executor(node: Mapping[str, Any] | None, *, progress: bool = True) -> Executor:
    """The executor a command's ``executor`` config node selects (None: local)."""
    from flint.assemble import build_config_for  # torch: not for the early connect

    name = str((node or {}).get("name", "local"))
    cls = EXECUTORS.get(name)
    if cls is None:
        raise ConfigError(f"unknown executor '{name}' (options: {', '.join(EXECUTORS)})")
    return cls(build_config_for(cls.Options, node or {}), progress=progress)
