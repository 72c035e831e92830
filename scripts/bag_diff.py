"""Compare two rosbag2 logs message by message: order, stamps, bytes, and how far images differ.

    .venv/bin/python scripts/bag_diff.py runs/a runs/b

Prints, per topic whose messages differ, how many do and the first stamp; for image topics also
the frames' largest per-channel difference (grey levels) and the most pixels one frame changes.
Exit status 0 when every message is byte-identical, 1 otherwise.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader

from flint.io.ros_convert import image_to_rgb
from flint.io.rosbag2_writer import ros2_typestore


def _messages(path: Path) -> list[tuple[str, str, int, bytes]]:
    with AnyReader([path], default_typestore=ros2_typestore()) as reader:
        return [(c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in reader.messages()]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    args = parser.parse_args(argv)
    a, b = _messages(args.a), _messages(args.b)
    print(f"{len(a)} / {len(b)} messages")
    if [m[:3] for m in a] != [m[:3] for m in b]:
        print("the topics, types or stamps differ in order or number")
        return 1
    store = ros2_typestore()
    differ: dict[str, list[int]] = {}
    worst: dict[str, tuple[int, int]] = {}
    for (topic, msgtype, stamp, x), (_, _, _, y) in zip(a, b, strict=True):
        if x == y:
            continue
        differ.setdefault(topic, []).append(stamp)
        if msgtype == "sensor_msgs/msg/Image":
            ix = image_to_rgb(store.deserialize_cdr(x, msgtype)).astype(np.int16)
            iy = image_to_rgb(store.deserialize_cdr(y, msgtype)).astype(np.int16)
            d = np.abs(ix - iy).max(axis=-1)
            level, pixels = worst.get(topic, (0, 0))
            worst[topic] = (max(level, int(d.max())), max(pixels, int((d > 0).sum())))
    per_topic = Counter(topic for topic, *_ in a)
    for topic, stamps in differ.items():
        line = f"{topic}: {len(stamps)} of {per_topic[topic]} differ, first at {stamps[0]}"
        if topic in worst:
            line += f"; at most {worst[topic][0]} grey level(s), {worst[topic][1]} pixels a frame"
        print(line)
    if not differ:
        print("every message identical")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
