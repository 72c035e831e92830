"""The paper's traversability head (D → 512 → 1 MLP per patch) and batched evaluation of many heads.

Several MLP heads on one backbone are fused into one matrix multiply (first layers stacked) and
one batched reduction (second layers), so an extra head costs one more slice of that multiply,
not another pass over the features.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping

import torch
from torch import nn

from flint.core.errors import ConfigError
from flint.core.interfaces import Backbone, Head

HIDDEN_DIM = 512

#: Head precisions of :class:`HeadBank` (and ``flint run head_precision=``).
PRECISIONS = ("fp32", "bf16", "auto")


class TraversabilityMLP(nn.Module):
    """``Linear(D, 512) → ReLU → Linear(512, 1)`` applied to every patch feature."""

    def __init__(self, feature_dim: int, hidden_dim: int = HIDDEN_DIM) -> None:
        super().__init__()
        self.fc1 = nn.Linear(feature_dim, hidden_dim)
        self.fc2 = nn.Linear(hidden_dim, 1)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """Logits ``(B, h, w)`` for features ``(B, D, h, w)``."""
        x = features.permute(0, 2, 3, 1)
        return self.fc2(torch.relu(self.fc1(x))).squeeze(-1)


class MLPHead(Head):
    """A trained :class:`TraversabilityMLP` with the metadata of what it was trained on."""

    name = "mlp"
    """Registered (as a checkpoint-loading subclass) by the built-in heads plugin."""

    def __init__(
        self,
        mlp: TraversabilityMLP,
        *,
        backbone_id: str,
        strategy: str,
        metadata: Mapping[str, object],
    ) -> None:
        super().__init__(None)
        self.mlp = mlp.eval()
        self.backbone_id = backbone_id
        self.feature_dim = mlp.fc1.in_features
        self.strategy = strategy
        self.metadata = dict(metadata)

    def logits(self, features: torch.Tensor) -> torch.Tensor:
        return self.mlp(features)


class HeadBank:
    """Evaluates named heads on one feature grid; MLP heads of equal D run as one fused op.

    ``precision``: ``"fp32"``; ``"bf16"`` (the fused heads in bfloat16 with fp32 outputs: on CPUs
    with AMX or AVX512-BF16 2.5-3x faster, probabilities within ~0.002 of fp32, see
    docs/speed.md; much slower on CPUs without bf16 units); or ``"auto"``: bf16 where
    :func:`bf16_is_fast` finds bf16 units on this CPU, else fp32. ``self.precision`` is the one
    used.
    """

    def __init__(self, heads: Mapping[str, Head], *, precision: str = "fp32") -> None:
        self.precision = resolve_precision(precision)
        self.heads = dict(heads)
        mlps = _fusable({n: h for n, h in self.heads.items() if isinstance(h, MLPHead)})
        self._fused_names = list(mlps)
        self._others = [n for n in self.heads if n not in mlps]
        self._w1 = self._b1 = self._w2 = self._b2 = torch.empty(0)
        if mlps:
            self._stack([m.mlp for m in mlps.values()])
        else:
            self.precision = "fp32"  # nothing fused: every head runs its own fp32 logits

    def _stack(self, mlps: list[TraversabilityMLP]) -> None:
        dtype = torch.bfloat16 if self.precision == "bf16" else torch.float32
        with torch.no_grad():
            w1 = torch.cat([m.fc1.weight for m in mlps])  # (N*K, D)
            self._w1 = w1.detach().contiguous().to(dtype)
            self._b1 = torch.cat([m.fc1.bias for m in mlps]).detach().to(dtype)
            self._w2 = torch.stack([m.fc2.weight[0] for m in mlps]).detach().to(dtype)  # (N, K)
            self._b2 = torch.cat([m.fc2.bias for m in mlps]).detach().float()

    def logits(self, features: torch.Tensor) -> dict[str, torch.Tensor]:
        """Logits ``(B, h, w)`` per head name for features ``(B, D, h, w)``."""
        out: dict[str, torch.Tensor] = {}
        with torch.inference_mode():
            if self._fused_names:
                out.update(self._fused(features))
            for name in self._others:
                out[name] = self.heads[name].logits(features)
        return out

    def probabilities(self, features: torch.Tensor) -> dict[str, torch.Tensor]:
        """Sigmoid of :meth:`logits`: traversability probability ``(B, h, w)`` per head."""
        return {name: torch.sigmoid(lg) for name, lg in self.logits(features).items()}

    def _fused(self, features: torch.Tensor) -> dict[str, torch.Tensor]:
        b, d, h, w = features.shape
        n, k = self._w2.shape
        x = features.permute(0, 2, 3, 1).reshape(-1, d).to(self._w1.dtype)
        hidden = torch.relu(torch.addmm(self._b1, x, self._w1.t())).view(-1, n, k)
        logits = torch.einsum("pnk,nk->pn", hidden, self._w2).float() + self._b2
        per_head = logits.t().reshape(n, b, h, w)
        return {name: per_head[i] for i, name in enumerate(self._fused_names)}


def _fusable(mlps: dict[str, MLPHead]) -> dict[str, MLPHead]:
    """The MLP heads that share the first one's layer sizes (the rest run one by one)."""
    if not mlps:
        return {}
    first = next(iter(mlps.values())).mlp.fc1.weight.shape
    return {n: h for n, h in mlps.items() if h.mlp.fc1.weight.shape == first}


def resolve_precision(precision: str) -> str:
    """``fp32`` or ``bf16``: ``precision`` checked, ``auto`` decided for this CPU."""
    if precision not in PRECISIONS:
        raise ConfigError(
            f"head precision must be one of {', '.join(PRECISIONS)}, got {precision!r}"
        )
    if precision == "auto":
        return "bf16" if bf16_is_fast() else "fp32"
    return precision


@functools.cache
def bf16_is_fast() -> bool:
    """Whether this CPU has bf16 matrix units that oneDNN may use (AMX or AVX512-BF16).

    Decided from the instruction sets, not by timing, so ``auto`` picks the same precision on
    every run of a machine. oneDNN's own check comes first: it honours ``ONEDNN_MAX_CPU_ISA``,
    so a capped run (docs/speed.md) gets fp32 as a CPU without those units would.
    """
    supported = getattr(getattr(torch.ops, "mkldnn", None), "_is_mkldnn_bf16_supported", None)
    if supported is None or not supported():
        return False
    cpu = torch.cpu
    checks = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
    return any(bool(getattr(cpu, name, lambda: False)()) for name in checks)


def random_mlp_head(backbone: Backbone, *, seed: int = 0, strategy: str = "test") -> MLPHead:
    """An untrained MLP head for ``backbone`` (random weights: for timing and plumbing only)."""
    torch.manual_seed(seed)
    mlp = TraversabilityMLP(backbone.feature_dim)
    return MLPHead(mlp, backbone_id=backbone.backbone_id, strategy=strategy, metadata={})
