"""``executor=local``: every task in this process, one after the other (the default)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from flint.executor.base import Executor, OnOutcome, Outcome, Task, Work, check_keys, run_task
from flint.executor.progress import JobProgress


@dataclass
class LocalOptions:
    """``executor=local``: the tasks run in the command's own process, in order."""

    name: str = "local"
    """The executor (local | ray)."""


class LocalExecutor(Executor):
    """Runs tasks in order in this process, on the caller's live objects where given."""

    name = "local"
    Options = LocalOptions
    in_process = True

    def __init__(self, options: LocalOptions | None = None, *, progress: bool = True) -> None:
        self.options = options or LocalOptions()
        self.progress = progress

    def map(
        self,
        work: Work,
        tasks: Sequence[Task],
        *,
        desc: str,
        state: Any = None,
        on_outcome: OnOutcome | None = None,
    ) -> dict[str, Outcome]:
        check_keys(tasks)
        if not tasks:
            return {}
        live = work.setup() if state is None else state
        progress = JobProgress(desc, len(tasks), enabled=self.progress)
        outcomes: dict[str, Outcome] = {}
        try:
            for task in tasks:
                progress.started(1)
                outcomes[task.key] = outcome = run_task(work, live, task)
                progress.finished(outcome.ok, 0)
                if on_outcome is not None:
                    on_outcome(outcome)
        finally:
            progress.close()
        return outcomes
