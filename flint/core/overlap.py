"""Threads that overlap the pipeline's stages with the backbone (the backbone, heads and OpenCV
release the GIL, so a second core does real work).

- :class:`Prefetcher` reads (decodes) frames ahead of the pipeline, and can make their backbone
  input (resize, normalise) there too.
- :class:`PostWorker` runs the heads, IPM and sinks of one batch while the backbone encodes the
  next; with the backbone on one core and the rest on the other this beats both cores taking
  turns whenever the backbone does not scale to two threads (measured in docs/speed.md).

Errors raised on these threads surface on the pipeline's thread; nothing is dropped silently.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import cast

import torch

from flint.core.errors import FlintError
from flint.core.interfaces import FrameSource
from flint.core.timing import StageTimer
from flint.core.types import FeatureGrid, Frame

_POLL_S = 0.05


class FrameReader:
    """Takes frames from the source on the calling thread, timed as ``source``."""

    def __init__(self, source: FrameSource, timer: StageTimer) -> None:
        self._frames: Iterator[Frame] = iter(source.frames())
        self._timer = timer

    def next(self) -> Frame | None:
        t0 = time.perf_counter()
        frame = next(self._frames, None)
        self._timer.add("source", time.perf_counter() - t0)
        return frame

    def prepared(self, frames: Sequence[Frame]) -> torch.Tensor | None:
        """The backbone input of ``frames`` if it was made ahead (never, here)."""
        return None

    def close(self) -> None:
        """Release the reader (before the source is closed)."""


@dataclass
class _Failure:
    """An exception raised on a worker thread, re-raised on the pipeline's thread."""

    error: BaseException


_END = object()


class _Worker:
    """A daemon thread with a bounded queue and a stop flag."""

    def __init__(self, target: Callable[[], None], depth: int, name: str) -> None:
        self._queue: queue.Queue[object] = queue.Queue(maxsize=max(1, depth))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=target, name=name, daemon=True)

    def _put(self, item: object) -> bool:
        """Queue ``item`` unless stopped first (never blocks past a stop)."""
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=_POLL_S)
                return True
            except queue.Full:
                continue
        return False

    def close(self) -> None:
        """Stop and wait for the thread; idempotent."""
        self._stop.set()
        self._thread.join()


Prepare = Callable[[Frame], torch.Tensor]
"""A frame's backbone input (the backbone's preprocess of its image), made ahead of time."""


class Prefetcher(FrameReader, _Worker):
    """Reads up to ``depth`` frames ahead on a background thread; its source time is
    ``source`` and what the pipeline still waits is ``source_wait``.

    With ``prepare``, the thread also makes each frame's backbone input (timed as
    ``preprocess``, on one torch thread: it runs beside the backbone), handed out by
    :meth:`prepared`. A frame whose input cannot be made gets none, so the pipeline's own
    preprocess raises its error and the frame is skipped as without prefetching.
    """

    def __init__(
        self, source: FrameSource, timer: StageTimer, depth: int, prepare: Prepare | None = None
    ) -> None:
        FrameReader.__init__(self, source, timer)
        _Worker.__init__(self, self._fill, depth, "flint-prefetch")
        self._prepare = prepare
        # keyed by id() and holding the frame itself: a frame kept here cannot be freed, so
        # its id is never another frame's while its input waits (even for a frame never asked)
        self._inputs: dict[int, tuple[Frame, torch.Tensor]] = {}
        self._thread.start()

    def _fill(self) -> None:
        torch.set_num_threads(1)  # this thread's own count: the backbone keeps the cores
        try:
            while True:
                frame = FrameReader.next(self)
                if frame is None:
                    break
                if not self._put((frame, self._input(frame))):
                    break
            self._put(_END)
        except BaseException as exc:  # handed to the consumer, which re-raises it
            self._put(_Failure(exc))

    def _input(self, frame: Frame) -> torch.Tensor | None:
        if self._prepare is None:
            return None
        t0 = time.perf_counter()
        try:
            return self._prepare(frame)
        except FlintError:  # the pipeline's own preprocess raises it again, on its thread
            return None
        finally:
            self._timer.add("preprocess", time.perf_counter() - t0)

    def close(self) -> None:
        _Worker.close(self)

    def next(self) -> Frame | None:
        t0 = time.perf_counter()
        item = self._queue.get()
        self._timer.add("source_wait", time.perf_counter() - t0)
        if isinstance(item, _Failure):
            raise item.error
        if item is _END:
            return None
        frame, ready = cast(tuple[Frame, torch.Tensor | None], item)
        if ready is not None:
            self._inputs[id(frame)] = (frame, ready)
        return frame

    def prepared(self, frames: Sequence[Frame]) -> torch.Tensor | None:
        """The batch input of ``frames`` made ahead (as the backbone's preprocess of the same
        images would make it), or None where any frame has none; forgets them either way."""
        kept = [self._inputs.pop(id(f), None) for f in frames]
        ready = [k[1] for k in kept if k is not None]
        if len(ready) != len(frames):
            return None
        return ready[0] if len(ready) == 1 else torch.cat(ready)  # no copy for one frame


Finish = Callable[[Sequence[Frame], FeatureGrid], None]
"""Heads, IPM, labels and sinks of one encoded batch."""


class PostWorker(_Worker):
    """Runs ``finish`` on each submitted batch, in order, one batch behind the backbone."""

    def __init__(self, finish: Finish, threads: int = 0) -> None:
        """``threads`` > 0: torch's thread count on this thread (a new thread otherwise takes
        whatever count another thread set last, e.g. the prefetch thread's one)."""
        super().__init__(self._work, 1, "flint-post")
        self._finish = finish
        self._threads = threads
        self._error: BaseException | None = None
        self._thread.start()

    def _work(self) -> None:
        if self._threads > 0:
            torch.set_num_threads(self._threads)
        while not self._stop.is_set():
            try:
                item = self._queue.get(timeout=_POLL_S)
            except queue.Empty:
                continue
            if item is _END:
                self._queue.task_done()
                return
            if self._error is None:
                frames, grid = cast(tuple[Sequence[Frame], FeatureGrid], item)
                try:
                    self._finish(frames, grid)
                except BaseException as exc:  # re-raised on the pipeline's thread
                    self._error = exc
            self._queue.task_done()

    def wait_idle(self) -> None:
        """Wait until every submitted batch is done (the next one then runs alone); raises
        what any of them raised."""
        self._queue.join()
        self._raise()

    def submit(self, frames: Sequence[Frame], grid: FeatureGrid) -> None:
        """Queue a batch (waits while the previous one is still in the heads); raises what an
        earlier batch raised."""
        self._raise()
        self._put((frames, grid))

    def finish(self) -> None:
        """Wait until every submitted batch is done; raises what any of them raised."""
        self._put(_END)
        self._thread.join()
        self._raise()

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error
