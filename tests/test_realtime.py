"""A live source keeps only the newest frame and counts drops; the pipeline takes one at a time."""

from __future__ import annotations

import threading

from flint.core.ipm import GridSpec
from flint.core.pipeline import Pipeline
from flint.core.realtime import LatestFrameSlot, LiveFrameSource
from flint.testing import FakeBackbone, RecordingSink, make_frame, random_head


def test_slot_keeps_only_the_newest() -> None:
    slot = LatestFrameSlot()
    for i in range(5):
        slot.put(make_frame(i))
    frame = slot.take(timeout=0.1)
    assert frame is not None and frame.stamp_ns == 4
    assert slot.dropped == 4 and slot.received == 5
    assert slot.take(timeout=0.01) is None


class BurstSource(LiveFrameSource):
    """Publishes a burst from another thread, faster than the consumer."""

    name = "burst"
    idle_timeout_s = 0.5

    def __init__(self, n: int) -> None:
        super().__init__(None)
        self.n = n
        self.first_taken = threading.Event()

    def start(self) -> None:
        def produce() -> None:
            self.offer(make_frame(0))
            self.first_taken.wait(2.0)  # the consumer is now busy with frame 0
            for i in range(1, self.n):
                self.offer(make_frame(i))

        threading.Thread(target=produce, daemon=True).start()


def test_pipeline_on_a_burst_drops_old_frames_never_queues() -> None:
    src = BurstSource(20)
    backbone = FakeBackbone()
    sink = RecordingSink()
    pipe = Pipeline(
        backbone, {"h": random_head(backbone)}, GridSpec(x_max=4, y_min=-2, y_max=2), [sink]
    )
    original = pipe.process

    def slow_process(frames, *rest):  # type: ignore[no-untyped-def]
        src.first_taken.set()
        threading.Event().wait(0.05)
        return original(frames, *rest)

    pipe.process = slow_process  # type: ignore[method-assign]
    summary = pipe.run(src)
    stamps = [e.frame.stamp_ns for e in sink.estimates]
    assert stamps[0] == 0 and stamps[-1] == 19  # the newest frame is always processed
    assert len(stamps) < 20 and summary.dropped == 20 - len(stamps)
    assert stamps == sorted(stamps)
