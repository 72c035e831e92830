"""The whole job's progress on the driver's terminal: tasks done / running / failed, and ETA."""

from __future__ import annotations

from tqdm import tqdm


class JobProgress:
    """One tqdm line per phase: ``labels 3/8 [00:12<00:20] running=2 failed=1``.

    tqdm's rate gives the ETA; ``running`` is what the executor reports (a local executor runs
    one task at a time; on a cluster it is the tasks holding resources there).
    """

    def __init__(self, desc: str, total: int, *, enabled: bool = True) -> None:
        self.bar = tqdm(total=total, desc=desc, unit="task", disable=not enabled, leave=True)
        self.failed = 0
        self.running = 0

    def started(self, running: int) -> None:
        """``running`` tasks are being worked on now."""
        if running != self.running:
            self.running = running
            self._postfix()

    def finished(self, ok: bool, running: int) -> None:
        """One task ended (``ok`` false: it failed); ``running`` are still being worked on."""
        self.failed += 0 if ok else 1
        self.running = running
        self._postfix(refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()

    def _postfix(self, refresh: bool = True) -> None:
        self.bar.set_postfix(running=self.running, failed=self.failed, refresh=refresh)
