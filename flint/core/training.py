"""Fitting an MLP head on cached patch features, as the paper trains its heads.

BCEWithLogitsLoss, AdamW (lr 1e-4, weight decay 0.01), cosine-annealed, 20 epochs, batch 256.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
import torch

from flint.core.errors import require_options
from flint.core.heads import TraversabilityMLP


@dataclass
class TrainConfig:
    """Optimiser settings of a head fit (defaults: the paper's)."""

    epochs: int = 20
    """Passes over the training patches."""
    lr: float = 1e-4
    """AdamW learning rate at the start of the cosine schedule."""
    weight_decay: float = 0.01
    """AdamW weight decay."""
    batch_size: int = 256
    """Patches per optimiser step."""
    seed: int = 0
    """Seed of the initial weights and the shuffling."""


def check_train_config(cfg: TrainConfig) -> None:
    """ConfigError unless ``cfg`` can train: at least one epoch, a positive learning rate and
    batch, a weight decay of 0 or more."""
    require_options(
        "train",
        (cfg.epochs >= 1, f"train.epochs must be 1 or more, got {cfg.epochs}"),
        (cfg.lr > 0, f"train.lr must be > 0, got {cfg.lr}"),
        (cfg.weight_decay >= 0, f"train.weight_decay must be 0 or more, got {cfg.weight_decay}"),
        (cfg.batch_size >= 1, f"train.batch_size must be 1 or more, got {cfg.batch_size}"),
    )


Batches = Callable[[int], Iterable[tuple[torch.Tensor, torch.Tensor]]]
"""epoch -> the (features (B, D), labels (B,)) batches of that epoch, in training order."""


@dataclass
class EpochResult:
    """One epoch of a head fit."""

    epoch: int
    train_loss: float
    val_loss: float | None = None
    val_auroc: float | None = None


@dataclass
class FitResult:
    """The best head of a fit (by validation AUROC, else the last) and every epoch's figures."""

    mlp: TraversabilityMLP
    best_epoch: int
    history: list[EpochResult] = field(default_factory=list)


def train_mlp(
    feature_dim: int,
    batches: Batches,
    steps_per_epoch: int,
    config: TrainConfig,
    val: tuple[torch.Tensor, torch.Tensor] | None = None,
    on_epoch: Callable[[EpochResult], None] | None = None,
) -> FitResult:
    """Train a (feature_dim -> 512 -> 1) head with BCE-with-logits and AdamW, the learning rate
    cosine-annealed over ``config.epochs * steps_per_epoch`` steps; keeps the epoch with the best
    validation AUROC (``val``: features (N, D), binary labels (N,))."""
    check_train_config(config)
    torch.manual_seed(config.seed)
    mlp = TraversabilityMLP(feature_dim)
    opt = torch.optim.AdamW(mlp.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    total = max(1, config.epochs * steps_per_epoch)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=total)
    loss_fn = torch.nn.BCEWithLogitsLoss()
    best: tuple[float, int, dict[str, torch.Tensor]] | None = None
    history = []
    for epoch in range(config.epochs):
        mlp.train()
        total_loss, count = 0.0, 0
        for x, y in batches(epoch):
            loss = loss_fn(_patch_logits(mlp, x), y.float())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if sched.last_epoch < total:
                sched.step()
            total_loss += loss.item() * len(y)
            count += len(y)
        result = EpochResult(epoch, total_loss / max(count, 1))
        if val is not None and len(val[1]):
            result.val_loss, result.val_auroc = _validate(mlp, val, loss_fn)
        history.append(result)
        score = result.val_auroc if result.val_auroc is not None else -result.train_loss
        score = score if np.isfinite(score) else -np.inf
        if best is None or score > best[0]:
            best = (score, epoch, {k: v.clone() for k, v in mlp.state_dict().items()})
        if on_epoch is not None:
            on_epoch(result)
    assert best is not None  # check_train_config: at least one epoch ran
    mlp.load_state_dict(best[2])
    return FitResult(mlp.eval(), best[1], history)


def _patch_logits(mlp: TraversabilityMLP, x: torch.Tensor) -> torch.Tensor:
    return mlp.fc2(torch.relu(mlp.fc1(x.float()))).squeeze(-1)


def _validate(
    mlp: TraversabilityMLP, val: tuple[torch.Tensor, torch.Tensor], loss_fn: torch.nn.Module
) -> tuple[float, float]:
    mlp.eval()
    with torch.no_grad():
        logits = torch.cat([_patch_logits(mlp, x) for x in val[0].split(8192)])
    loss = float(loss_fn(logits, val[1].float()))
    return loss, auroc(logits.numpy(), val[1].numpy())


def fit_mlp(
    features: torch.Tensor,
    labels: torch.Tensor,
    config: TrainConfig,
    on_epoch: Callable[[int, float], None] | None = None,
) -> TraversabilityMLP:
    """Train a head on in-memory ``features`` (N, D) with binary ``labels`` (N,)."""
    if len(features) != len(labels) or len(features) == 0:
        raise ValueError(
            f"need matching, non-empty features and labels, got {len(features)} and {len(labels)}"
        )
    gen = torch.Generator().manual_seed(config.seed)

    def batches(epoch: int) -> Iterable[tuple[torch.Tensor, torch.Tensor]]:
        for idx in torch.randperm(len(features), generator=gen).split(config.batch_size):
            yield features[idx], labels[idx]

    steps = -(-len(features) // config.batch_size)
    report = None if on_epoch is None else lambda r: on_epoch(r.epoch, r.train_loss)
    return train_mlp(features.shape[1], batches, steps, config, on_epoch=report).mlp


def auroc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve (Mann-Whitney U with average ranks for ties)."""
    labels = labels.astype(bool)
    n_pos, n_neg = int(labels.sum()), int((~labels).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(scores, kind="mergesort")
    ranks = np.empty(len(scores))
    ranks[order] = np.arange(1, len(scores) + 1)
    _, inverse, counts = np.unique(scores, return_inverse=True, return_counts=True)
    sums = np.bincount(inverse, weights=ranks)
    ranks = (sums / counts)[inverse]
    return float((ranks[labels].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))
