"""Would another int8 scheme for the features make int8 heads accurate enough to be a default?

    .venv/bin/python scripts/head_int8_smoothing.py runs/demo/heads runs/demo/features

Simulates ``head_precision=int8`` (``flint.core.heads.HeadBank``: weights per output channel,
features per patch, symmetric, the bias inside the multiply) on every ``*.safetensors`` head of
the first folder, and variants of how the features are quantised:

- per-channel smoothing (SmoothQuant's): the features divided per channel by
  s_j = max|x_j|^a / max|w_j|^(1-a) and the first layer's weights multiplied by it (a = 0: no
  smoothing, as built);
- outlier channels kept in fp32 (LLM.int8()'s decomposition): the k channels with the largest
  maxima, multiplied in fp32 beside the int8 product of the rest;
- weights only: fp32 features against int8 weights (how much of the error is the weights');
- a scale per patch and per part of the features (EfficientNet-Lite0's 40 / 112 / 320
  channels, or groups of 64), symmetric or asymmetric (a zero point per patch).

The channel maxima come from frames 60-159 of each feature file of the second folder, the errors
against fp32 from its first 50 frames (disjoint). Prints, per file, the largest and the mean
absolute probability difference over all heads.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import torch
from safetensors.torch import load_file

from flint.core.heads import HeadBank
from flint.io.checkpoint import load_head

EFFICIENTNET_PARTS = (40, 112, 320)
"""EfficientNet-Lite0's feature channels per tapped block, in order."""


def fake_int8(x: torch.Tensor, dim: int, asymmetric: bool = False) -> torch.Tensor:
    """``x`` rounded to 255 levels per slice along ``dim`` (symmetric, or with a zero point)."""
    if not asymmetric:
        scale = x.abs().amax(dim=dim, keepdim=True).clamp_min(1e-12) / 127
        return torch.round(x / scale).clamp(-127, 127) * scale
    low, high = x.amin(dim=dim, keepdim=True), x.amax(dim=dim, keepdim=True)
    scale = (high - low).clamp_min(1e-12) / 255
    return torch.round((x - low) / scale) * scale + low


def main(heads_dir: Path, features_dir: Path) -> None:
    heads = {p.stem: load_head(p) for p in sorted(heads_dir.glob("*.safetensors"))}
    grids = {}
    for path in sorted(features_dir.rglob("*.safetensors")):
        tensors = [t for t in load_file(path).values() if t.ndim == 4]
        if tensors:
            grids[path.stem] = tensors[0].float()
    bank = HeadBank(heads)  # fp32: its stacked first and second layers
    w1, b1, w2, b2 = bank._w1, bank._b1, bank._w2, bank._b2
    d = w1.shape[1]
    calib = torch.cat([g[60:160] for g in grids.values()]).transpose(0, 1).reshape(d, -1)
    x_max, w_max = calib.abs().amax(dim=1).clamp_min(1e-5), w1.abs().amax(dim=0).clamp_min(1e-5)
    n, k = w2.shape

    def second(hidden: torch.Tensor) -> torch.Tensor:
        return torch.bmm(w2.view(n, 1, k), hidden.view(n, k, -1)).view(n, -1) + b2[:, None]

    def smoothed(s: torch.Tensor) -> Callable[[torch.Tensor], torch.Tensor]:
        """As built (the bias a feature row of ones), with the smoothing ``s`` migrated."""

        def first(x: torch.Tensor) -> torch.Tensor:
            w = torch.cat([w1 * s, b1[:, None]], dim=1)
            xs = torch.cat([x / s[:, None], torch.ones(1, x.shape[1])])
            return fake_int8(w, dim=1) @ fake_int8(xs, dim=0)

        return first

    def outliers_fp32(count: int) -> Callable[[torch.Tensor], torch.Tensor]:
        kept = torch.zeros(d, dtype=torch.bool)
        kept[torch.argsort(x_max, descending=True)[:count]] = True

        def first(x: torch.Tensor) -> torch.Tensor:
            w = torch.cat([w1[:, ~kept], b1[:, None]], dim=1)
            xs = torch.cat([x[~kept], torch.ones(1, x.shape[1])])
            return fake_int8(w, dim=1) @ fake_int8(xs, dim=0) + w1[:, kept] @ x[kept]

        return first

    def per_part(sizes: list[int], asymmetric: bool) -> Callable[[torch.Tensor], torch.Tensor]:
        def first(x: torch.Tensor) -> torch.Tensor:
            parts = [fake_int8(p, dim=0, asymmetric=asymmetric) for p in x.split(sizes)]
            return fake_int8(w1, dim=1) @ torch.cat(parts) + b1[:, None]

        return first

    def weights_only(x: torch.Tensor) -> torch.Tensor:
        return fake_int8(w1, dim=1) @ x + b1[:, None]

    schemes: list[tuple[str, Callable[[torch.Tensor], torch.Tensor]]] = []
    for a in (0.0, 0.25, 0.5, 0.75):
        s = x_max**a / w_max ** (1 - a) if a else torch.ones(d)
        schemes.append((f"smoothing a = {a:.2f}" + (" (as built)" if not a else ""), smoothed(s)))
    schemes += [(f"{c} outlier channels in fp32", outliers_fp32(c)) for c in (8, 16, 32, 64)]
    schemes.append(("int8 weights, fp32 features", weights_only))
    groups = {"per part": list(EFFICIENTNET_PARTS), "per 64 channels": [64] * (d // 64)}
    if sum(EFFICIENTNET_PARTS) != d:
        del groups["per part"]  # another backbone's features
    if d % 64:
        groups["per 64 channels"].append(d % 64)
    for label, sizes in groups.items():
        schemes.append((f"a scale {label}", per_part(sizes, False)))
        schemes.append((f"a scale {label}, asymmetric", per_part(sizes, True)))
    schemes.append(("per patch, asymmetric", per_part([d], True)))

    print(f"{len(heads)} heads ({', '.join(heads)}), D = {d}; calibration frames 60-159")
    for label, first in schemes:
        row = []
        for name, g in grids.items():
            x = g[:50].transpose(0, 1).reshape(d, -1)
            exact = torch.sigmoid(second((w1 @ x + b1[:, None]).relu()))
            error = (exact - torch.sigmoid(second(first(x).relu()))).abs()
            row.append(f"{name} max {error.max():.4f} mean {error.mean():.5f}")
        print(f"{label}: " + " | ".join(row))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
