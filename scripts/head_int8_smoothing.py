"""Would per-channel smoothing (SmoothQuant's) make int8 heads accurate enough to be a default?

    .venv/bin/python scripts/head_int8_smoothing.py runs/demo/heads runs/demo/features

Simulates ``head_precision=int8`` (``flint.core.heads.HeadBank``: weights per output channel,
features per patch, symmetric, the bias inside the multiply) on every ``*.safetensors`` head of
the first folder, with the features divided per channel by s_j = max|x_j|^a / max|w_j|^(1-a)
and the first layer's weights multiplied by it (a = 0: no smoothing, as built). The channel
maxima come from frames 60-159 of each feature file of the second folder, the errors against
fp32 from its first 50 frames (disjoint). Prints, per file, the largest and the mean absolute
probability difference over all heads.
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch
from safetensors.torch import load_file

from flint.core.heads import HeadBank
from flint.io.checkpoint import load_head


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

    def int8(x: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        w = torch.cat([w1 * s, b1[:, None]], dim=1)
        w_scale = w.abs().amax(dim=1, keepdim=True) / 127
        xs = torch.cat([x / s[:, None], torch.ones(1, x.shape[1])])
        x_scale = xs.abs().amax(dim=0, keepdim=True) / 127
        sums = torch.round(w / w_scale).clamp(-127, 127) @ torch.round(xs / x_scale)
        return second(sums.clamp_min(0) * w_scale * x_scale)

    print(f"{len(heads)} heads ({', '.join(heads)}), D = {d}; calibration frames 60-159")
    for a in (0.0, 0.25, 0.5, 0.75):
        s = x_max**a / w_max ** (1 - a) if a else torch.ones(d)
        row = []
        for name, g in grids.items():
            x = g[:50].transpose(0, 1).reshape(d, -1)
            exact = torch.sigmoid(second((w1 @ x + b1[:, None]).relu()))
            error = (exact - torch.sigmoid(int8(x, s))).abs()
            row.append(f"{name} max {error.max():.4f} mean {error.mean():.5f}")
        print(f"a = {a:.2f}: " + " | ".join(row))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
