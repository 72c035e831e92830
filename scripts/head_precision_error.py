"""How far a head precision's probabilities are from fp32's, on trained heads and real features.

    .venv/bin/python scripts/head_precision_error.py runs/demo/heads runs/demo/features \
        [--precision int8] [--frames 50]

Every ``*.safetensors`` head in the first folder (``make demo`` trains four) is run through a
fp32 :class:`~flint.core.heads.HeadBank` and one at ``--precision`` on the first ``--frames``
feature grids of each feature file in the second (a ``flint label`` feature cache); per file and
head it prints the largest, the mean and the 99.9th-percentile absolute difference.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from safetensors.torch import load_file

from flint.core.heads import HeadBank
from flint.io.checkpoint import load_head


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("heads", type=Path)
    parser.add_argument("features", type=Path)
    parser.add_argument("--precision", default="int8")
    parser.add_argument("--frames", type=int, default=50)
    args = parser.parse_args()
    heads = {p.stem: load_head(p) for p in sorted(args.heads.glob("*.safetensors"))}
    exact, other = HeadBank(heads), HeadBank(heads, precision=args.precision)
    print(f"heads {', '.join(heads)}; {other.precision} against fp32")
    for path in sorted(args.features.rglob("*.safetensors")):
        grids = [t for t in load_file(path).values() if t.ndim == 4]
        if not grids:
            continue
        feats = grids[0][: args.frames].float()
        a, b = exact.probabilities(feats), other.probabilities(feats)
        for name in heads:
            error = (a[name] - b[name]).abs().flatten()
            print(
                f"{path.stem:>14} {name:>6}: max {error.max():.4f}, mean {error.mean():.5f}, "
                f"99.9th percentile {error.quantile(0.999):.4f} ({len(feats)} frames)"
            )


if __name__ == "__main__":
    main()
