"""STEGO's segmentation head, trained by correspondence distillation on frozen features.

The backbone is never trained: :func:`train_head` sees only its feature grids. The head is a
per-patch map (STEGO's 1x1 convolutions, applied here to lists of patches, which is the same
thing), so a step evaluates it only on the patches the loss samples.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from flint.core.threads import available_cpus
from flint_stego.config import StegoConfig
from flint_stego.correspondence import Teacher, Term, student_loss, teach


class SegmentationHead(nn.Module):
    """Features ``(..., D)`` to codes ``(..., C)``: a linear branch plus a nonlinear one
    (linear, ReLU, linear), on features standardised by the fit sample's channel statistics."""

    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, feature_dim: int, code_dim: int, hidden_dim: int) -> None:
        super().__init__()
        hidden = hidden_dim or feature_dim
        self.linear = nn.Linear(feature_dim, code_dim)
        self.nonlinear = nn.Sequential(
            nn.Linear(feature_dim, hidden), nn.ReLU(), nn.Linear(hidden, code_dim)
        )
        self.register_buffer("mean", torch.zeros(feature_dim))
        self.register_buffer("std", torch.ones(feature_dim))

    def standardise(self, feats: torch.Tensor) -> torch.Tensor:
        return (feats - self.mean).div_(self.std)

    def forward(self, standardised: torch.Tensor) -> torch.Tensor:
        return self.linear(standardised) + self.nonlinear(standardised)

    def fold(self) -> FoldedHead:
        """The trained head for inference, standardisation folded into its first layers."""
        with torch.no_grad():
            lin, first, last = self.linear, self.nonlinear[0], self.nonlinear[2]
            assert isinstance(first, nn.Linear) and isinstance(last, nn.Linear)
            weight = torch.cat([lin.weight, first.weight]) / self.std
            bias = torch.cat([lin.bias + last.bias, first.bias]) - weight @ self.mean
            return FoldedHead(weight.T.contiguous(), bias, last.weight.T.contiguous())


@dataclass(frozen=True)
class FoldedHead:
    """A :class:`SegmentationHead` as two matrix products: ``[linear | hidden] = x W_in + b``,
    code = linear + ReLU(hidden) W_out (the output bias moved into the linear branch)."""

    w_in: torch.Tensor
    """(D, C + H)"""
    b_in: torch.Tensor
    """(C + H,)"""
    w_out: torch.Tensor
    """(H, C)"""

    def scoring(self, centroids: torch.Tensor) -> FoldedHead:
        """This head followed by the dot products with ``centroids`` ``(k, C)``, folded into its
        two matrix products (everything after the ReLU is linear): its outputs are the ``(M, k)``
        scores the clusters are assigned by, at fewer multiply-adds than codes then scores
        (D x (k + H) + H x k instead of D x (C + H) + H x C + C x k)."""
        c = self.w_out.shape[1]
        t = centroids.T.float()  # (C, k)
        with torch.no_grad():
            w_in = torch.cat([self.w_in[:, :c] @ t, self.w_in[:, c:]], dim=1).contiguous()
            b_in = torch.cat([self.b_in[:c] @ t, self.b_in[c:]])
            return FoldedHead(w_in, b_in, (self.w_out @ t).contiguous())

    def __call__(self, feats: torch.Tensor) -> torch.Tensor:
        """Codes ``(M, C)`` of raw features ``(M, D)`` (any strides), not normalised."""
        with torch.inference_mode():
            z = torch.addmm(self.b_in, feats, self.w_in)
            code_dim = self.w_out.shape[1]
            return torch.addmm(z[:, :code_dim], z[:, code_dim:].relu_(), self.w_out)


def new_head(feature_dim: int, config: StegoConfig) -> SegmentationHead:
    """A head initialised (PyTorch's default init) from ``config.seed``, leaving the global RNG
    as it was."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        return SegmentationHead(feature_dim, config.code_dim, config.hidden_dim)


def nearest_frames(features: torch.Tensor, k: int) -> torch.Tensor:
    """(N, k') indices of each frame's k' = min(k, N - 1) most similar other frames, by cosine
    similarity of their mean-pooled features ``(N, D, h, w)`` (STEGO's k-NN table)."""
    n = len(features)
    if n == 1:
        return torch.zeros(1, 1, dtype=torch.long)
    pooled = F.normalize(features.mean(dim=(2, 3)), dim=1)
    sims = pooled @ pooled.T
    sims.fill_diagonal_(-torch.inf)
    return sims.topk(min(k, n - 1), dim=1).indices


def channel_stats(points: torch.Tensor, most: int = 65_536) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-channel mean and std (D,) of patch features ``(N, P, D)``, over an evenly strided
    subset of at most about ``most`` patches (plenty for a standardisation), by two float32
    matrix products (mean, then centred squares)."""
    rows = points.reshape(-1, points.shape[2])
    rows = rows[:: max(1, len(rows) // most)]
    ones = torch.full((1, len(rows)), 1.0 / len(rows))
    mean = ones @ rows
    std = (ones @ (rows - mean).square()).sqrt()
    return mean[0], std[0].clamp_min(1e-6)


def patch_major(features: torch.Tensor) -> torch.Tensor:
    """``(N, h*w, D)`` contiguous copy of feature grids ``(N, D, h, w)``: a patch's features lie
    together, so gathering random patches reads whole rows. Transposed a frame at a time (one
    frame's grid stays in cache: four times faster than one permuted copy of the whole sample)."""
    n, d, h, w = features.shape
    out = torch.empty(n, h * w, d, dtype=features.dtype, device=features.device)
    for frame, grid in zip(out, features.reshape(n, d, h * w), strict=True):
        frame.copy_(grid.T)
    return out


def gather(points: torch.Tensor, frames: torch.Tensor, patches: torch.Tensor) -> torch.Tensor:
    """(B, P, D) features of ``patches`` (B, P) of ``frames`` (B,) from ``(N, h*w, D)``."""
    return points[frames[:, None], patches]


def channel_dropout_(feats: torch.Tensor, p: float, generator: torch.Generator) -> torch.Tensor:
    """STEGO's ``Dropout2d`` on points ``(B, P, D)``, in place (the step's gathered points are
    its own copies, and a fresh product of this size costs page faults): whole channels of a
    frame zeroed with probability ``p``, the rest scaled by 1 / (1 - p)."""
    if p <= 0.0:
        return feats
    keep = torch.rand(feats.shape[0], 1, feats.shape[2], generator=generator) >= p
    return feats.mul_(keep / (1.0 - p))


def train_head(
    features: torch.Tensor, config: StegoConfig, generator: torch.Generator, *, threads: int = 1
) -> SegmentationHead:
    """A head trained on ``features`` (N, D, h, w) with STEGO's correspondence loss: each step
    samples ``feature_samples``² patches of ``batch_size`` frames and of one k-NN frame each.

    The teacher (the feature correlations, no gradient) of step k + 1 is computed on a second
    thread while step k's gradient is: its inputs are drawn, in the generator's order, as soon
    as step k's are, where ``threads`` >= 2 and this process may use two CPUs. The same
    operations on the same tensors as one thread doing it all, so the same weights bit for bit;
    otherwise the teacher is computed in line."""
    n, d = features.shape[:2]
    points = patch_major(features)
    head = new_head(d, config)
    head.mean, head.std = channel_stats(points)
    nns = nearest_frames(features, config.num_neighbors)
    optimiser = torch.optim.Adam(head.parameters(), lr=config.lr)
    head.train()
    terms = _terms(config)
    with _teacher_thread(threads) as submit:

        def with_teacher(step: Step | None) -> tuple[Step, Future[Teacher]] | None:
            """``step`` and its teacher, under way."""
            if step is None:
                return None
            opts = {"neg_samples": config.neg_samples, "pointwise": config.pointwise}
            return step, submit(teach, *step.signal, **opts, **terms)

        steps = (
            draw_step(head, points, frames, nns, config, generator)
            for frames in _batches(n, config, generator)
        )
        ahead = with_teacher(next(steps, None))
        while ahead is not None:
            step, teacher = ahead
            ahead = with_teacher(next(steps, None))
            loss = student_loss(
                teacher.result(),
                head(step.inputs[0]),
                head(step.inputs[1]),
                zero_clamp=config.zero_clamp,
                **terms,
            )
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
    return head.eval()


def _batches(n: int, config: StegoConfig, generator: torch.Generator) -> Iterator[torch.Tensor]:
    """Each step's frames: ``epochs`` random orders of the ``n`` frames cut into batches (an
    epoch's order drawn when its first batch is asked for)."""
    batch = min(config.batch_size, n)
    for _ in range(config.epochs):
        order = torch.randperm(n, generator=generator)
        for start in range(0, n - batch + 1, batch):
            yield order[start : start + batch]


@dataclass(frozen=True)
class Step:
    """One step's draws: the head's inputs (standardised, channels dropped) and the teacher's
    (the same points, channels dropped independently), for the batch and its k-NN partners."""

    inputs: tuple[torch.Tensor, torch.Tensor]
    signal: tuple[torch.Tensor, torch.Tensor]


def draw_step(
    head: SegmentationHead,
    points: torch.Tensor,
    frames: torch.Tensor,
    nns: torch.Tensor,
    config: StegoConfig,
    generator: torch.Generator,
) -> Step:
    """Draw a batch's partners, patches and dropout masks (needs the head's standardisation
    only, never its trained weights, so a step can be drawn before the previous one trains)."""
    c = config
    pick = torch.randint(nns.shape[1], (len(frames),), generator=generator)
    partners = nns[frames, pick]
    size = (len(frames), c.feature_samples**2)
    f1 = gather(points, frames, torch.randint(points.shape[1], size, generator=generator))
    f2 = gather(points, partners, torch.randint(points.shape[1], size, generator=generator))
    x1, x2 = (channel_dropout_(head.standardise(f), c.dropout, generator) for f in (f1, f2))
    s1, s2 = (channel_dropout_(f, c.dropout, generator) for f in (f1, f2))  # x1, x2 are made
    return Step((x1, x2), (s1, s2))


def _terms(c: StegoConfig) -> dict[str, Term]:
    return {
        "intra": Term(c.pos_intra_weight, c.pos_intra_shift),
        "inter": Term(c.pos_inter_weight, c.pos_inter_shift),
        "negative": Term(c.neg_inter_weight, c.neg_inter_shift),
    }


@contextmanager
def _teacher_thread(threads: int) -> Iterator[Callable[..., Future[Teacher]]]:
    """A submit function: a second thread at the caller's torch thread count where ``threads``
    and the CPUs this process may use are two or more, else a call in line that returns a
    finished future."""
    if threads < 2 or available_cpus() < 2:

        def now(fn: Callable[..., Teacher], *args: object, **kwargs: object) -> Future[Teacher]:
            done: Future[Teacher] = Future()
            done.set_result(fn(*args, **kwargs))
            return done

        yield now
        return
    caller = torch.get_num_threads()
    with ThreadPoolExecutor(1, initializer=_set_threads, initargs=(caller,)) as pool:
        yield pool.submit


def _set_threads(count: int) -> None:
    """Fix this thread's torch thread count. A thread's first torch call sets its count from the
    last one set anywhere in the process, so that call is made first (else another thread's
    ``set_num_threads`` before this thread's first operator would decide its count)."""
    torch.get_num_threads()
    torch.set_num_threads(count)
