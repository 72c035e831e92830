"""STEGO's correspondence distillation loss (Hamilton et al. 2022, eq. 3-4).

For two sets of patches the frozen backbone's feature correlation ``F`` (cosine similarity of
every pair) is the teacher; the code correlation ``S`` of the same pairs is pushed up where
``F`` exceeds a shift ``b`` and down where it falls below: ``L = -mean((F - b) * max(S, 0))``.
Three pairings make the loss: a frame with itself (intra), with one of its k nearest
neighbour frames (inter) and with random other frames (negatives), each with its own shift and
weight. Written from the paper and its reference code (``src/modules.py``), not copied.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class Term:
    """One pairing of the loss: its weight and the shift ``b`` subtracted from ``F``."""

    weight: float
    shift: float


def correlation(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(B, P, T, Q) dot products of every unit point of ``a`` (B, P, C) with every unit point of
    each frame's T partner sets ``b`` (B, T, Q, C): their cosine similarities."""
    n, t, q, c = b.shape
    return torch.bmm(a, b.reshape(n, t * q, c).transpose(1, 2)).view(n, -1, t, q)


def partner_index(b: int, offsets: list[int]) -> torch.Tensor:
    """(B, T) int64: the frame (i + offsets[t]) mod B that is frame i's partner set t."""
    return (torch.arange(b)[:, None] + torch.tensor(offsets)) % b


def cyclic_partners(x: torch.Tensor, offsets: list[int]) -> torch.Tensor:
    """(B, T, P, C) partner sets of points ``x`` (B, P, C): set t of frame i holds the points of
    frame (i + offsets[t]) mod B. Offsets 0, 1, ..., T - 1 (T <= B) are read as overlapping
    windows of ``x`` with its first T - 1 frames appended, without copying each set (this is for
    the teacher, without gradient: a window view's backward would be a slow scatter)."""
    b, t = len(x), len(offsets)
    if offsets != list(range(t)) or t > b or x.requires_grad:
        return x[partner_index(b, offsets)]
    frames = torch.cat([x, x[: t - 1]]) if t > 1 else x.contiguous()
    step = frames.stride(0)
    return frames.as_strided((b, t, *x.shape[1:]), (step, step, *frames.stride()[1:]))


def feature_correlation(f1: torch.Tensor, f2: torch.Tensor, *, pointwise: bool) -> torch.Tensor:
    """The teacher ``F`` (B, P, T, Q) of unit backbone features, no gradient.

    ``pointwise`` (STEGO's default) centres each row, so a point's partners compete with each
    other, then restores each pairing's overall mean: the shift keeps its meaning.
    """
    with torch.no_grad():
        fd = correlation(f1, f2)
        if pointwise:  # in place: the products are large, and a fresh one costs page faults
            mean = fd.mean(dim=(0, 1, 3), keepdim=True)
            fd.sub_(fd.mean(dim=3, keepdim=True))
            fd.sub_(fd.mean(dim=(0, 1, 3), keepdim=True)).add_(mean)
    return fd


@dataclass(frozen=True)
class Teacher:
    """A step's targets ``F - shift``, without gradient: ``own`` (B, P, T, Q) for each frame
    with itself and its T - 1 negative partners, ``near`` (B, P, 1, Q) with its k-NN frame."""

    own: torch.Tensor
    near: torch.Tensor


def pairing_offsets(b: int, neg_samples: int) -> list[int]:
    """The partner offsets of a batch of ``b`` frames: 0 (the frame itself), then the j-th of
    ``neg_samples`` negatives is the frame 1 + j mod (b - 1) places further along (cyclically)."""
    return [0] + ([1 + j % (b - 1) for j in range(neg_samples)] if b > 1 else [])


def teach(
    feats: torch.Tensor,
    feats_nn: torch.Tensor,
    *,
    intra: Term,
    inter: Term,
    negative: Term,
    neg_samples: int,
    pointwise: bool = True,
) -> Teacher:
    """The :class:`Teacher` of backbone points ``feats`` (B, P, D) and ``feats_nn`` (B, Q, D)
    (one k-NN frame of each): needs no codes, so it can be computed ahead of the step."""
    with torch.no_grad():
        f1, f2 = F.normalize(feats, dim=2), F.normalize(feats_nn, dim=2)
        offsets = pairing_offsets(len(feats), neg_samples)
        shifts = torch.tensor([intra.shift] + [negative.shift] * (len(offsets) - 1))
        own = feature_correlation(f1, cyclic_partners(f1, offsets), pointwise=pointwise)
        near = feature_correlation(f1, f2[:, None], pointwise=pointwise)
        return Teacher(own.sub_(shifts.view(1, 1, -1, 1)), near.sub_(torch.tensor(inter.shift)))


def pairing_losses(
    target: torch.Tensor, c1: torch.Tensor, c2: torch.Tensor, *, zero_clamp: bool = True
) -> torch.Tensor:
    """(T,) ``-mean(target * clamp(S))`` of unit codes ``c1`` (B, P, C) against each frame's T
    partner sets ``c2`` (B, T, Q, C), ``target`` (B, P, T, Q) a :class:`Teacher`'s.
    ``zero_clamp`` (STEGO's default) clamps ``S`` at 0, so codes that are already
    anti-correlated are not pushed further apart."""
    cd = correlation(c1, c2)
    if zero_clamp:
        cd = torch.relu(cd)  # clamp at 0; relu's backward is the cheaper one
    # a sum divided afterwards: the gradient of a mean, without dividing all of it
    return -(cd * target).sum(dim=(0, 1, 3)) / (cd.numel() // cd.shape[2])


def student_loss(
    teacher: Teacher,
    codes: torch.Tensor,
    codes_nn: torch.Tensor,
    *,
    intra: Term,
    inter: Term,
    negative: Term,
    zero_clamp: bool = True,
) -> torch.Tensor:
    """The weighted sum of the intra, k-NN inter and averaged negative terms of codes ``codes``
    (B, P, C) and ``codes_nn`` (B, Q, C) against ``teacher`` (of the same points). The
    frame-with-itself and negative pairings are evaluated together, as one batched product."""
    c1, c2 = F.normalize(codes, dim=2), F.normalize(codes_nn, dim=2)
    b, t = len(codes), teacher.own.shape[2]
    partners = partner_index(b, pairing_offsets(b, t - 1))
    own = pairing_losses(teacher.own, c1, c1[partners], zero_clamp=zero_clamp)
    near = pairing_losses(teacher.near, c1, c2[:, None], zero_clamp=zero_clamp)[0]
    loss = intra.weight * own[0] + inter.weight * near
    if t > 1:
        loss = loss + negative.weight * own[1:].mean()
    return loss


def correspondence_loss(
    feats: torch.Tensor,
    feats_nn: torch.Tensor,
    codes: torch.Tensor,
    codes_nn: torch.Tensor,
    *,
    intra: Term,
    inter: Term,
    negative: Term,
    neg_samples: int,
    pointwise: bool = True,
    zero_clamp: bool = True,
) -> torch.Tensor:
    """The weighted sum of the intra, k-NN inter and random-negative terms: :func:`teach` then
    :func:`student_loss`.

    ``feats``/``codes`` (B, P, D)/(B, P, C) are points of a batch of frames in random order,
    ``feats_nn``/``codes_nn`` points of one nearest-neighbour frame of each. The j-th of
    ``neg_samples`` negative pairings matches every frame with the one j places further along
    the batch (cyclically): a random other frame, as STEGO's random permutations give.
    """
    terms = {"intra": intra, "inter": inter, "negative": negative}
    teacher = teach(feats, feats_nn, neg_samples=neg_samples, pointwise=pointwise, **terms)
    return student_loss(teacher, codes, codes_nn, zero_clamp=zero_clamp, **terms)
