"""Trained heads for evaluation: found by name or path, checked against the backbone."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from flint.core.errors import ConfigError
from flint.core.interfaces import Backbone, Head
from flint.core.pipeline import check_heads
from flint.io.checkpoint import load_head


def head_path(name: str) -> Path:
    """A head given by name (``$FLINT_HEADS/<name>.safetensors``, FLINT_HEADS defaulting to
    ./heads) or by path."""
    if name.endswith(".safetensors") or "/" in name:
        return Path(name).expanduser()
    return Path(os.environ.get("FLINT_HEADS", "heads")) / f"{name}.safetensors"


def load_heads(names: list[str], backbone: Backbone) -> dict[str, Head]:
    """Every head, checked against the backbone before anything runs."""
    if not names:
        raise ConfigError(
            "no heads to evaluate: pass heads=[traj,stego] (names or checkpoint paths)"
        )
    heads: dict[str, Head] = {}
    for name in names:
        path = head_path(name)
        head = load_head(path, backbone_id=backbone.backbone_id, feature_dim=backbone.feature_dim)
        heads[path.stem if "/" in name or name.endswith(".safetensors") else name] = head
    check_heads(backbone, heads)
    return heads


def head_probabilities(heads: dict[str, Head], features: torch.Tensor) -> dict[str, np.ndarray]:
    """(h, w) traversability probability of each head for one frame's (1, D, h, w) features."""
    with torch.inference_mode():
        return {n: torch.sigmoid(h.logits(features))[0].float().numpy() for n, h in heads.items()}
