"""A live source keeps only the newest frame and counts drops; the pipeline takes one at a time."""

from __future__ import annotations

import logging
import threading
import time

import pytest

from flint.core.ipm import GridSpec
from flint.core.pipeline import Pipeline
from flint.core.realtime import LatestFrameSlot, LiveFrameSource
from flint.io.live_source import LiveRosSource, LiveSourceConfig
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


class SilentSource(LiveFrameSource):
    """Offers ``n`` frames at once, then nothing."""

    name = "silent"
    idle_timeout_s = 0.6
    silence_warning_s = 0.2

    def __init__(self, n: int) -> None:
        super().__init__(None)
        self.n = n

    def start(self) -> None:
        for i in range(self.n):
            self.offer(make_frame(i))


def test_a_silent_live_source_warns_once_per_silence_then_ends_at_its_idle_timeout(
    caplog: pytest.LogCaptureFixture,
) -> None:
    for n in (0, 1):
        caplog.clear()
        src = SilentSource(n)
        with caplog.at_level(logging.WARNING, logger="flint.core.realtime"):
            t0 = time.monotonic()
            frames = list(src.frames())
            waited = time.monotonic() - t0
        assert len(frames) == n and 0.55 <= waited < 2.0
        warnings = [r.getMessage() for r in caplog.records]
        assert len(warnings) == 1, warnings
        assert f"source=silent: no frame for 0 s; {n} frames received so far" in warnings[0]


def test_the_silence_warning_of_a_ros_source_says_which_topic_is_missing() -> None:
    class Quiet(LiveRosSource):
        name = "quiet"

        def start(self) -> None:
            pass

    src = Quiet(LiveSourceConfig(image_topic="/cam/image"))
    said = src.waiting_for()
    assert "/cam/image 0" in said and "nothing arrived on /cam/image" in said, said
    src.on_message("/cam/image", object())  # no camera info yet: skipped, counted
    said = src.waiting_for()
    assert "/cam/image 1" in said
    assert "images arrive but no camera info on /camera/camera_info" in said, said
