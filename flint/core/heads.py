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
PRECISIONS = ("fp32", "bf16", "int8", "auto")
INT8_PAD = 8
"""int8 heads multiply features padded by this many columns: a constant 1 (the first layer's
bias rides in the multiply) and zeros (``torch._int_mm`` wants inner sizes in multiples of 8)."""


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
    docs/speed.md; much slower on CPUs without bf16 units); ``"int8"`` (the first layer as an
    int8 x int8 -> int32 multiply, ``torch._int_mm``: weights per output channel, each patch's
    features per patch, symmetric, the bias inside the multiply; the second layer in fp32 on the
    exact int32 sums, with the scales folded into its weights: on CPUs with int8 dot-product
    units, VNNI or AMX, about twice as fast as fp32, but probabilities up to ~0.06 from fp32's
    on trained heads and real features, so only when asked for: docs/speed.md); or
    ``"auto"``: bf16 where :func:`bf16_is_fast` finds bf16 units on this CPU, else fp32.
    ``self.precision`` is the one used.
    """

    def __init__(self, heads: Mapping[str, Head], *, precision: str = "fp32") -> None:
        self.precision = resolve_precision(precision)
        self.heads = dict(heads)
        mlps = _fusable({n: h for n, h in self.heads.items() if isinstance(h, MLPHead)})
        self._fused_names = list(mlps)
        self._others = [n for n in self.heads if n not in mlps]
        self._w1 = self._b1 = self._w2 = self._b2 = torch.empty(0)
        self._buffers: dict[str, torch.Tensor] = {}
        """Work tensors kept from call to call (:meth:`_buffer`)."""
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
            if self.precision == "int8":
                self._quantise()

    def _quantise(self) -> None:
        """int8 first layer: [W1 | b1 | 0] per output channel, symmetric; its scales go into
        the second layer's weights (ReLU commutes with a positive scale)."""
        nk = self._w1.shape[0]
        pad = torch.zeros(nk, INT8_PAD - 1)
        wide = torch.cat([self._w1, self._b1[:, None], pad], dim=1)  # (N*K, D + pad)
        scale = wide.abs().amax(dim=1).clamp_min(torch.finfo(torch.float32).tiny) / 127.0
        q = torch.round(wide / scale[:, None]).clamp(-127, 127).to(torch.int8)
        self._w1 = q.contiguous()  # (N*K, D + pad): the A of torch._int_mm
        self._w2 = (self._w2 * scale.view(self._w2.shape)).contiguous()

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
        """Every fused head's logits, computed feature-major: ``W1 @ X`` with X the ``(D, B·h·w)``
        features as the backbone lays them out (a view for one frame: no transposing copy),
        then the second layers as one batched matrix-vector product over the patches."""
        b, d, h, w = features.shape
        n, k = self._w2.shape
        cols = b * h * w
        x = features.transpose(0, 1).reshape(d, cols)
        scale: torch.Tensor | None = None  # int8: each patch's, folded out of the first layer
        if self.precision == "int8":
            hidden, scale = self._hidden_int8(x)
        else:
            hidden = self._hidden(x)
        logits = torch.bmm(self._w2.view(n, 1, k), hidden.view(n, k, cols)).view(n, cols).float()
        if scale is not None:
            logits *= scale
        per_head = (logits + self._b2[:, None]).view(n, b, h, w)
        return {name: per_head[i] for i, name in enumerate(self._fused_names)}

    def _hidden(self, x: torch.Tensor) -> torch.Tensor:
        """The first layer's ReLU'd outputs ``(N*K, cols)`` in fp32 or bf16."""
        hidden = self._buffer("hidden", (self._w1.shape[0], x.shape[1]), self._w1.dtype)
        return torch.addmm(self._b1[:, None], self._w1, x.to(self._w1.dtype), out=hidden).relu_()

    def _hidden_int8(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The first layer's ReLU'd int32 sums as fp32 ``(N*K, cols)`` and each patch's scale
        ``(1, cols)`` (the weights' scales are in the second layer): the features quantised per
        patch (a column here), with the constant-1 bias row and the zero rows below them."""
        d, cols = x.shape
        wide = self._buffer("wide", (d + INT8_PAD, cols), torch.float32, bias_row=d)
        wide[:d].copy_(x)
        scale = wide.abs().amax(dim=0, keepdim=True).div_(127.0)  # >= 1/127: the bias row
        q = torch.round(wide / scale).to(torch.int8)  # |q| <= 127 by the scale
        sums = self._buffer("sums", (self._w1.shape[0], cols), torch.int32)
        torch._int_mm(self._w1, q, out=sums).clamp_min_(0)  # ReLU on the exact sums
        hidden = self._buffer("hidden", sums.shape, torch.float32)
        return hidden.copy_(sums), scale

    def _buffer(
        self, name: str, shape: tuple[int, ...], dtype: torch.dtype, bias_row: int | None = None
    ) -> torch.Tensor:
        """A kept work tensor (fresh multi-megabyte tensors every frame were slower:
        docs/speed.md, fifth pass); made anew when the shape or type changes. Its contents are
        whatever the last call left; one made with ``bias_row`` starts as zeros with that row
        all ones (and callers leave those rows alone)."""
        kept = self._buffers.get(name)
        if kept is None or tuple(kept.shape) != tuple(shape) or kept.dtype != dtype:
            kept = self._buffers[name] = torch.zeros(shape, dtype=dtype)
            if bias_row is not None:
                kept[bias_row] = 1.0
        return kept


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
