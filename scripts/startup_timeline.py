"""Where a `flint run` spends its start-up, and how long a bag's first pass takes.

    .venv/bin/python scripts/startup_timeline.py run +head=stego \
        head.stego.checkpoint=runs/demo/heads/stego.safetensors \
        source.path=runs/demo/test_logs/arid_3 sink=[mcap] out=/tmp/startup max_frames=1
    .venv/bin/python scripts/startup_timeline.py --first-pass runs/demo/test_logs/arid_3

The first form runs the command in this process with the start-up's main calls wrapped and prints
when each began and ended, in seconds since the process started (as the run summary's
``first frame … after launch`` counts): torch's import, the registry, composing the config, each
plugin built, the backbone's compiled model, the bag's first pass, the first frame's stages.
The second times ``BagSource``'s first pass over a bag seven times (min / median). docs/speed.md,
seventh pass.
"""

from __future__ import annotations

import functools
import importlib
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

from flint.core.timing import process_age_s

_T0 = time.perf_counter() - process_age_s()


def _mark(what: str) -> None:
    print(f"[{time.perf_counter() - _T0:6.2f} s] {what}", file=sys.stderr, flush=True)


_mark("flint.core.timing imported")
import torch  # noqa: E402, F401  (timed: most of the start-up)

_mark("torch imported")

WRAPPED = (
    ("flint.core.registry", "Registry.load"),
    ("flint.core.registry", "Registry.create"),
    ("flint.config", "compose_config"),
    ("flint.plugins.backbones.runtime", "_ov_compiled"),
    ("flint.core.pipeline", "Pipeline.run"),
    ("flint.io.bag_source", "BagSource._first_pass"),
    ("flint.core.pipeline", "Pipeline.encode"),
    ("flint.core.pipeline", "Pipeline.estimate"),
    ("flint.core.pipeline", "Pipeline.emit"),
)


def _wrap(module: str, qualname: str) -> None:
    owner: Any = importlib.import_module(module)
    *path, name = qualname.split(".")
    for part in path:
        owner = getattr(owner, part)
    original: Callable[..., Any] = getattr(owner, name)

    @functools.wraps(original)
    def timed(*args: Any, **kwargs: Any) -> Any:
        _mark(f"> {qualname}")
        try:
            return original(*args, **kwargs)
        finally:
            _mark(f"< {qualname}")

    setattr(owner, name, timed)


def _first_pass(path: str) -> None:
    from flint.io.bag_reader import open_bag
    from flint.io.bag_source import BagSource, BagSourceConfig

    source = BagSource(BagSourceConfig(path=path))
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        with open_bag(source.path) as bag:
            source._first_pass(bag)
        times.append(time.perf_counter() - t0)
    print(f"first pass of {path}: min {min(times):.3f} s, median {statistics.median(times):.3f} s")


def main() -> int:
    args = sys.argv[1:]
    if args[:1] == ["--first-pass"]:
        _first_pass(args[1])
        return 0
    for module, qualname in WRAPPED:
        _wrap(module, qualname)
    from flint.cli import main as flint_main

    code = flint_main(args)
    _mark("end")
    return code


if __name__ == "__main__":
    sys.exit(main())
