"""What every executor runs: tasks of a phase of work, each a function of small arguments.

A command splits its job into :class:`Task`\\ s (one run's labels, one log's evaluation) that
share one :class:`Work`: the phase's configuration as plain data (config dicts, paths, names),
picklable so a cluster can ship it. Each process that runs tasks turns the work into live
objects once (:meth:`Work.setup`: the registry, the backbone, the strategies) and hands them to
every task it runs (:meth:`Work.run`). Big inputs travel by path (shared storage), never in the
arguments.

A task that fails on bad input (a :class:`~flint.core.errors.FlintError` or an ``OSError``)
fails alone: its :class:`Outcome` carries the message and the other tasks go on. Anything else
is a bug and propagates, as it would without an executor.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import Any, ClassVar

from flint.core.errors import FlintError


@dataclass(frozen=True)
class Task:
    """One unit of scheduling: a key unique within its phase and the work's arguments."""

    key: str
    """Names the task in progress, errors and results (a run's name, ``log/head``)."""
    args: Any
    """Small and picklable: names, paths, fingerprints; never frames or tensors."""


@dataclass(frozen=True)
class Outcome:
    """What a task returned, or the message of the bad input it failed on."""

    key: str
    value: Any = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


class Work(ABC):
    """What the tasks of one phase share (picklable), and how one task runs."""

    @abstractmethod
    def setup(self) -> Any:
        """The live objects the tasks need, built once per process (plugins from config)."""

    @abstractmethod
    def run(self, state: Any, args: Any) -> Any:
        """Run one task on ``state`` (what :meth:`setup` made); returns a small picklable value."""


def run_task(work: Work, state: Any, task: Task) -> Outcome:
    """Run ``task``; bad input becomes a failed :class:`Outcome`, the same on every executor."""
    try:
        return Outcome(task.key, work.run(state, task.args))
    except (FlintError, OSError) as exc:
        return Outcome(task.key, error=f"{type(exc).__name__}: {exc}")


OnOutcome = Callable[[Outcome], None]
"""Called with each task's outcome as it finishes (see :meth:`Executor.map`)."""


class Executor(ABC):
    """Runs the tasks of a phase and returns every outcome; a context manager (connects on
    enter, lets go of what it started on exit)."""

    name: ClassVar[str]
    Options: ClassVar[type]
    """The options dataclass of the ``executor`` config group's node that selects it."""
    in_process: ClassVar[bool]
    """Tasks run in the caller's process (their own progress bars may show there)."""

    @abstractmethod
    def __init__(self, options: Any = None, *, progress: bool = True) -> None:
        """``options``: an instance of :attr:`Options`; ``progress``: show the job's line."""

    @abstractmethod
    def map(
        self,
        work: Work,
        tasks: Sequence[Task],
        *,
        desc: str,
        state: Any = None,
        on_outcome: OnOutcome | None = None,
    ) -> dict[str, Outcome]:
        """Every task's outcome, by key. ``state``: live objects the caller already built for
        ``work`` (used where tasks run in the caller's process, never shipped); ``desc``
        names the phase in the progress line; ``on_outcome`` is called here, on the caller's
        side, with each outcome as it comes in (the other tasks go on meanwhile where they
        run elsewhere), so the caller can start what waits on only some of them."""

    def prepare(self, work: Work, *, tasks: int = 0) -> None:  # noqa: B027 - nothing to do locally
        """Start what the coming tasks of ``work`` need, ahead of them (on a cluster: connect,
        and have up to ``tasks`` workers build ``work``'s live objects while the caller goes on
        with its own start). Results never depend on it; only how soon the first tasks run."""

    def close(self) -> None:  # noqa: B027 - an executor that starts nothing has nothing to close
        """Let go of what :meth:`__enter__` started."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def check_keys(tasks: Sequence[Task]) -> None:
    """Task keys are unique within a phase (outcomes are returned by key)."""
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        dupes = sorted({k for k in keys if keys.count(k) > 1})
        raise ValueError(f"task keys must be unique within a phase: {dupes}")
