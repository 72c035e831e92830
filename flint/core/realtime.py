"""Live sources: a one-slot buffer that keeps only the newest frame and counts what it dropped.

A sensor callback ``offer``s frames as they arrive; the pipeline takes the newest one when it is
ready. Nothing queues, so latency stays one frame no matter how slow the backbone is.
"""

from __future__ import annotations

import logging
import threading
import time
from abc import abstractmethod
from collections.abc import Iterator
from typing import Any, ClassVar

from flint.core.interfaces import FrameSource
from flint.core.types import Frame

log = logging.getLogger(__name__)


class LatestFrameSlot:
    """Thread-safe single slot: ``put`` replaces an untaken frame (a drop), ``take`` waits."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._frame: Frame | None = None
        self._closed = False
        self.dropped = 0
        self.received = 0

    def put(self, frame: Frame) -> None:
        with self._cond:
            if self._frame is not None:
                self.dropped += 1
            self._frame = frame
            self.received += 1
            self._cond.notify()

    def take(self, timeout: float | None = None) -> Frame | None:
        """The newest frame, waiting up to ``timeout`` s; None on timeout or after close."""
        with self._cond:
            self._cond.wait_for(lambda: self._frame is not None or self._closed, timeout)
            frame, self._frame = self._frame, None
            return frame

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed


class LiveFrameSource(FrameSource):
    """Base of sensor-driven sources: call :meth:`offer` from the receive callback.

    ``frames()`` yields the newest frame each time the consumer asks, until :meth:`close` or,
    when ``idle_timeout_s`` > 0, until no frame arrived for that long. When no frame came for
    ``silence_warning_s`` (at the start, or after frames stopped) it logs one warning with
    :meth:`waiting_for`, so a wrong topic or a silent camera is not an empty progress bar.
    """

    live: ClassVar[bool] = True
    idle_timeout_s: float = 0.0
    silence_warning_s: float = 5.0

    def __init__(self, config: Any = None) -> None:
        super().__init__(config)
        self.slot = LatestFrameSlot()

    @abstractmethod
    def start(self) -> None:
        """Begin receiving (subscribe, start the sensor thread)."""

    def offer(self, frame: Frame) -> None:
        self.slot.put(frame)
        self.stats.dropped = self.slot.dropped

    def waiting_for(self) -> str:
        """What the source is waiting for and what it received, for the silence warning."""
        return f"{self.slot.received} frames received so far"

    def frames(self) -> Iterator[Frame]:
        self.start()
        last, warned = time.monotonic(), False
        while not self.slot.closed:
            deadlines = [last + self.idle_timeout_s] if self.idle_timeout_s else []
            if not warned and self.silence_warning_s > 0:
                deadlines.append(last + self.silence_warning_s)
            timeout = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
            frame = self.slot.take(timeout)
            if frame is None:
                silent = time.monotonic() - last
                if self.slot.closed or (self.idle_timeout_s and silent >= self.idle_timeout_s):
                    return
                if not warned and silent >= self.silence_warning_s:
                    warned = True
                    log.warning(
                        "source=%s: no frame for %.0f s; %s", self.name, silent, self.waiting_for()
                    )
                continue
            self.stats.delivered += 1
            yield frame
            last, warned = time.monotonic(), False

    def close(self) -> None:
        self.slot.close()
