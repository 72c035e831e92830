"""``flint train``: the MLP head of one strategy, from ``flint label``'s shards and feature cache.

The paper's recipe (BCE with logits masked by abstain, AdamW lr 1e-4 weight decay 0.01, cosine
annealing, 20 epochs, batch 256), on the by-run split ``flint label`` made; validation loss and
AUROC every epoch; the checkpoint of the best epoch, with what it was trained on.
"""

from __future__ import annotations

import time
from collections.abc import Generator, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from flint.assemble import apply_process_options, top_level_options
from flint.core.command import Command
from flint.core.errors import ConfigError, require_options
from flint.core.hookspecs import Register, hookimpl
from flint.core.training import EpochResult, TrainConfig, check_train_config, train_mlp
from flint.io.checkpoint import HeadMetadata, save_head
from flint.io.outputs import check_writable
from flint.label.dataset import LabelSet
from flint.label.store import write_json_atomic

Pair = tuple[torch.Tensor, torch.Tensor]


@dataclass
class TrainOptions:
    """The options of ``flint train``."""

    labels: str = "labels"
    """The output folder of flint label."""
    out: str = ""
    """The head checkpoint to write ("" = heads/<strategy>.safetensors)."""
    train: TrainConfig = field(default_factory=TrainConfig)
    """Optimiser settings (the paper's)."""
    max_patches: int = 128
    """Labelled patches drawn per frame and epoch (0 = all). The paper trains on every patch on a
    GPU; on 2 CPU cores a fresh draw of 128 per frame each epoch keeps 20 epochs over 3,000
    frames within minutes."""
    val_patches: int = 64
    """Labelled patches per validation frame (one fixed draw)."""
    buffer_chunks: int = 8
    """Chunks of 32 frames shuffled together before batches are cut."""
    validate: bool = True
    """Hold out flint label's validation runs (an empty one is an error); false: train on every
    run without validation, keeping the epoch of lowest training loss (a quick preview, not a
    result)."""
    permute_labels: bool = False
    """Shuffle the labels across patches (a control: such a head must not beat chance)."""
    threads: int = 1
    """torch intra-op threads (0 = torch's default). The head is small: on a busy 2-core machine
    (load ~9) one thread trained 5 epochs in 11 s where torch's default took 64 s, and it leaves
    a core to everything else."""
    progress: bool = True
    """Show progress bars."""
    log_level: str = "INFO"
    """Python logging level."""


class TrainCommand(Command):
    """Train one strategy's head on its labels."""

    name = "train"
    help = "train a strategy's MLP head on flint label's output (the paper's recipe)"
    config_name = "train"
    options = TrainOptions

    def run(self, cfg: Any) -> int:
        opts: TrainOptions = top_level_options(TrainOptions, cfg)
        check_train_config(opts.train)
        require_options(
            "flint train",
            (opts.max_patches >= 0, f"max_patches must be 0 (all) or more, got {opts.max_patches}"),
            (opts.val_patches >= 1, f"val_patches must be 1 or more, got {opts.val_patches}"),
            (opts.buffer_chunks >= 1, f"buffer_chunks must be 1 or more, got {opts.buffer_chunks}"),
        )
        apply_process_options(opts.log_level, opts.threads)
        chosen = list(cfg.get("strategy") or {})
        if len(chosen) != 1:
            raise ConfigError(
                f"flint train learns one strategy's labels: pass strategy=<name> (got {chosen or 'none'})"
            )
        strategy = str(chosen[0])
        out = Path(opts.out or f"heads/{strategy}.safetensors")
        check_writable(out, "out", folder=False)  # before minutes of training, not after
        data = LabelSet(opts.labels, strategy)
        if opts.validate:
            train_runs, val_runs = data.runs("train"), data.runs("val")
        else:
            train_runs, val_runs = sorted(data.shards), []
        t0 = time.perf_counter()
        rng = np.random.default_rng([opts.train.seed, 1])
        val = _collect(data, val_runs, opts.val_patches, rng) if val_runs else None
        steps = _steps_per_epoch(data, train_runs, opts)
        bar = tqdm(
            total=opts.train.epochs,
            desc=f"train {strategy}",
            unit="epoch",
            disable=not opts.progress,
        )

        def on_epoch(r: EpochResult) -> None:
            bar.update(1)
            bar.set_postfix(
                loss=f"{r.train_loss:.4f}", val_auroc=f"{r.val_auroc or float('nan'):.4f}"
            )

        result = train_mlp(
            data.feature_dim,
            lambda epoch: _batches(data, train_runs, opts, epoch),
            steps,
            opts.train,
            val,
            on_epoch,
        )
        bar.close()
        seconds = time.perf_counter() - t0
        best = result.history[result.best_epoch]
        report = {
            "strategy": strategy,
            "labels": str(data.folder),
            "upper_bound": data.upper_bound,
            "permute_labels": opts.permute_labels,
            "train_runs": train_runs,
            "val_runs": val_runs,
            "val_patches": 0 if val is None else len(val[1]),
            "best_epoch": result.best_epoch,
            "val_auroc": best.val_auroc,
            "val_loss": best.val_loss,
            "seconds": round(seconds, 2),
            "history": [asdict(h) for h in result.history],
            "config": asdict(opts.train),
        }
        meta = HeadMetadata(
            data.backbone_id,
            data.feature_dim,
            strategy,
            training=report,
            dataset_fingerprint=data.fingerprint,
        )
        save_head(out, result.mlp, meta)
        write_json_atomic(out.with_suffix(".json"), report)
        print(
            f"trained {strategy} in {seconds:.1f} s ({opts.train.epochs} epochs, {steps} steps "
            f"each): best epoch {result.best_epoch}, val AUROC {_auroc(best.val_auroc)}"
        )
        print(f"wrote {out}")
        return 0


def _auroc(value: float | None) -> str:
    return "- (no validation)" if value is None else f"{value:.4f}"


def _collect(
    data: LabelSet, runs: list[str], per_frame: int, rng: np.random.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    xs, ys = [], []
    for run in runs:
        for x, y in data.patches(run, per_frame, rng):
            xs.append(x)
            ys.append(y)
    if not xs or not sum(len(y) for y in ys):
        raise ConfigError(f"the validation runs {runs} hold no labelled patch")
    return torch.cat(xs), torch.cat(ys)


def _steps_per_epoch(data: LabelSet, runs: list[str], opts: TrainOptions) -> int:
    patches = 0
    for run in runs:
        shard = data.shard(run)
        labelled = (shard.labels >= 0).reshape(len(shard.rows), -1).sum(1)
        cap = labelled.clamp(max=opts.max_patches) if opts.max_patches else labelled
        patches += int(cap.sum())
    if not patches:
        raise ConfigError(f"the training runs {runs} of {data.folder} hold no labelled patch")
    return -(-patches // opts.train.batch_size)


def _batches(
    data: LabelSet, runs: list[str], opts: TrainOptions, epoch: int
) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
    """One epoch's batches: runs in a shuffled order, chunks shuffled together in a buffer."""
    rng = np.random.default_rng([opts.train.seed, epoch, 7])
    gen = torch.Generator().manual_seed(int(rng.integers(2**31)))
    size = opts.train.batch_size
    buffer: list[tuple[torch.Tensor, torch.Tensor]] = []
    rest: tuple[torch.Tensor, torch.Tensor] | None = None
    for run in [runs[i] for i in rng.permutation(len(runs))]:
        for chunk in data.patches(run, opts.max_patches, rng):
            buffer.append(chunk)
            if len(buffer) >= opts.buffer_chunks:
                rest = yield from _flush(buffer, rest, size, gen, opts.permute_labels)
                buffer = []
    rest = yield from _flush(buffer, rest, size, gen, opts.permute_labels)
    if rest is not None and len(rest[1]):
        yield rest


def _flush(
    buffer: list[tuple[torch.Tensor, torch.Tensor]],
    rest: tuple[torch.Tensor, torch.Tensor] | None,
    size: int,
    gen: torch.Generator,
    permute: bool,
) -> Generator[Pair, None, Pair | None]:
    """Shuffle the buffered chunks (and the remainder of the last flush); yield full batches
    and return what is left for the next flush."""
    parts = ([rest] if rest is not None else []) + buffer
    if not parts:
        return None
    x = torch.cat([p[0] for p in parts])
    y = torch.cat([p[1] for p in parts])
    order = torch.randperm(len(y), generator=gen)
    x, y = x[order], y[order]
    if permute:
        y = y[torch.randperm(len(y), generator=gen)]
    full = len(y) // size * size
    for i in range(0, full, size):
        yield x[i : i + size], y[i : i + size]
    return x[full:], y[full:]


@hookimpl
def register_commands(register: Register) -> None:
    register(TrainCommand)
