"""Fakes and contract checks for FLINT plugin authors (and FLINT's own tests).

The fakes implement the real ABCs, so code under test cannot tell them apart from production
plugins. The ``check_*`` functions are contract tests: call them from your plugin's test suite
on your own objects, e.g. ``check_backbone(MyBackbone(MyBackbone.Config()))``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from flint.core.heads import MLPHead, random_mlp_head
from flint.core.hookspecs import Register, hookimpl
from flint.core.interfaces import (
    Backbone,
    CostmapSink,
    FrameSource,
    Head,
    LabelSample,
    LabelStrategy,
)
from flint.core.trajectory import Trajectory
from flint.core.types import Estimate, Frame, PatchLabels, forward_camera

__all__ = [
    "Emitted",
    "FakeBackbone",
    "ListFrameSource",
    "RecordingSink",
    "check_backbone",
    "check_head",
    "check_label_strategy",
    "check_sink",
    "check_source",
    "fake_plugin",
    "forward_camera",
    "make_frame",
    "random_head",
    "recorded",
]


@dataclass
class FakeBackboneConfig:
    feature_dim: int = 8
    """D of the fake features."""
    input_size: list[int] = field(default_factory=lambda: [64, 64])
    """(H, W) the image is resized to; multiples of 16."""


class FakeBackbone(Backbone):
    """Cheap deterministic features: per-patch mean colour through a fixed random projection.

    Patches of equal colour get equal features, so a head can learn colour → traversability.
    """

    name = "fake"
    Config = FakeBackboneConfig
    patch_size = 16
    mean = (0.0, 0.0, 0.0)
    std = (1.0, 1.0, 1.0)

    def __init__(self, config: FakeBackboneConfig | None = None) -> None:
        super().__init__(config)
        self.feature_dim = self.config.feature_dim
        self.input_size = (int(self.config.input_size[0]), int(self.config.input_size[1]))
        gen = torch.Generator().manual_seed(0)
        self.projection = torch.randn(self.feature_dim, 3, generator=gen)
        self.calls = 0

    def forward(self, batch: torch.Tensor) -> torch.Tensor:
        self.calls += 1
        pooled = torch.nn.functional.avg_pool2d(batch, self.patch_size)  # (B, 3, h, w)
        return torch.einsum("dc,bchw->bdhw", self.projection, pooled)


class ListFrameSource(FrameSource):
    """Yields a fixed list of frames; ``live=True`` mimics a sensor for drop accounting."""

    name = "list"

    def __init__(self, frames: Sequence[Frame], *, live: bool = False) -> None:
        super().__init__(None)
        self._frames = list(frames)
        self.live = live  # type: ignore[misc]  # instance override of the class capability
        self.closed = False

    def frames(self) -> Iterator[Frame]:
        for f in self._frames:
            self.stats.delivered += 1
            yield f

    def close(self) -> None:
        self.closed = True


class RecordingSink(CostmapSink):
    """Keeps every estimate it receives, for assertions."""

    name = "recording"

    def __init__(self, config: object = None) -> None:
        super().__init__(config)
        self.estimates: list[Estimate] = []
        self.opened = self.closed = 0

    def open(self) -> None:
        self.opened += 1

    def write(self, estimate: Estimate) -> None:
        self.estimates.append(estimate)

    def close(self) -> None:
        self.closed += 1


def make_frame(
    stamp_ns: int = 0,
    *,
    image: np.ndarray | None = None,
    T_odom_base: np.ndarray | None = None,
    width: int = 128,
    height: int = 96,
    seed: int = 0,
) -> Frame:
    """A frame of a forward camera with a random (or given) image."""
    cam, T_bc = forward_camera(width, height)
    if image is None:
        image = np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)
    return Frame(stamp_ns, image, cam, T_bc, T_odom_base, frame_id="camera_optical")


def driving_sample(
    *,
    grid_shape: tuple[int, int] = (12, 16),
    speed_m_s: float = 1.5,
    horizon_s: float = 2.0,
    ground_truth: dict[str, np.ndarray] | None = None,
    **frame_options: Any,
) -> LabelSample:
    """A :class:`LabelSample` of a robot driving straight ahead at ``speed_m_s`` over the
    horizon (a forward camera 1 m up, a random image unless ``image=`` is given)."""
    frame = make_frame(T_odom_base=np.eye(4), **frame_options)
    if ground_truth:
        frame.ground_truth.update(ground_truth)
    t = np.arange(0.0, horizon_s + 1e-9, 0.05)
    poses = np.repeat(np.eye(4)[None], len(t), axis=0)
    poses[:, 0, 3] = speed_m_s * t
    future = Trajectory(np.round(t * 1e9).astype(np.int64) + frame.stamp_ns, poses)
    return LabelSample(frame, grid_shape, future=future)


def random_head(backbone: Backbone, *, seed: int = 0, strategy: str = "test") -> MLPHead:
    """An untrained MLP head for ``backbone`` (random weights; for plumbing tests only)."""
    return random_mlp_head(backbone, seed=seed, strategy=strategy)


def check_backbone(backbone: Backbone, image_size: tuple[int, int] = (96, 128)) -> None:
    """Contract: declared capabilities match what :meth:`Backbone.extract` returns."""
    h, w = image_size
    imgs = [np.random.default_rng(i).integers(0, 256, (h, w, 3), dtype=np.uint8) for i in range(2)]
    grid = backbone.extract(imgs)
    assert grid.features.shape == (2, backbone.feature_dim, *backbone.grid_shape), (
        grid.features.shape
    )
    assert grid.features.dtype == torch.float32
    assert torch.isfinite(grid.features).all()
    assert grid.backbone_id == backbone.backbone_id
    single = backbone.extract(imgs[:1]).features
    assert torch.allclose(single[0], grid.features[0], atol=1e-4), "batching changes features"
    ih, iw = backbone.input_size
    assert ih % backbone.patch_size == 0 and iw % backbone.patch_size == 0


def check_head(head: Head, grid_shape: tuple[int, int] = (4, 5)) -> None:
    """Contract: a head maps ``(B, D, h, w)`` features to ``(B, h, w)`` finite logits."""
    feats = torch.randn(2, head.feature_dim, *grid_shape)
    with torch.inference_mode():
        out = head.logits(feats)
    assert out.shape == (2, *grid_shape), out.shape
    assert torch.isfinite(out).all()


def check_label_strategy(strategy: LabelStrategy, sample: LabelSample) -> PatchLabels:
    """Contract: labels have the sample's grid shape and only -1/0/1; returns them."""
    labels = strategy.label(sample)
    assert isinstance(labels, PatchLabels)
    assert labels.labels.shape == sample.grid_shape, labels.labels.shape
    assert labels.labels.dtype == np.int8
    assert set(np.unique(labels.labels)) <= {-1, 0, 1}
    assert labels.strategy == strategy.name
    return labels


@dataclass(frozen=True)
class Emitted:
    """One costmap as a sink's output holds it, read back independently of the sink."""

    stamp_ns: int
    head: str
    data: np.ndarray | None = None
    """The (height, width) int8 cells, where the output keeps them (a picture does not)."""


def check_sink(
    sink: CostmapSink,
    estimates: Sequence[Estimate],
    read_back: Callable[[], Iterable[Emitted]],
    *,
    ready: Callable[[], object] | None = None,
) -> list[Emitted]:
    """Contract: a sink opens, takes every estimate, closes, and emitted what it was given.

    ``read_back`` reads the sink's output (a file, a subscriber's samples) after it closed,
    without the sink's help. Each head's costmap of every estimate must be there exactly once,
    with its stamp, and cell for cell where the output keeps cells. Anything else the sink
    emitted must be all unknown (a live sink's staleness or shutdown grid). ``ready`` runs after
    open and before the first write (wait for a subscriber to match). Returns what was read.
    """
    expected = {(e.frame.stamp_ns, h): c for e in estimates for h, c in e.costmaps.items()}
    assert expected, "give the contract at least one estimate with a costmap"
    with sink:
        if ready is not None:
            ready()
        for est in estimates:
            sink.write(est)
    got = list(read_back())
    keys = [(g.stamp_ns, g.head) for g in got if (g.stamp_ns, g.head) in expected]
    missing = sorted(set(expected) - set(keys))
    assert not missing, f"{type(sink).__name__} did not emit (stamp, head) {missing}"
    assert len(keys) == len(set(keys)), f"{type(sink).__name__} emitted a costmap twice"
    for g in got:
        given = expected.get((g.stamp_ns, g.head))
        if given is None:
            assert g.data is not None and (g.data == -1).all(), (
                f"{type(sink).__name__} emitted {g.stamp_ns} / {g.head}, which it was not given"
            )
        elif g.data is not None:
            assert np.array_equal(g.data, given.data), f"cells of {g.stamp_ns} / {g.head} differ"
    return got


def recorded(sink: RecordingSink) -> list[Emitted]:
    """What a :class:`RecordingSink` kept, as :func:`check_sink` reads it back."""
    return [
        Emitted(e.frame.stamp_ns, h, c.data.copy())
        for e in sink.estimates
        for h, c in e.costmaps.items()
    ]


def check_source(source: FrameSource, *, min_frames: int = 1) -> list[Frame]:
    """Contract: a source that yields frames passes its own preflight, and yields Frames in
    non-decreasing time order; returns them."""
    source.preflight()
    frames = list(source.frames())
    source.close()
    assert len(frames) >= min_frames, f"expected ≥ {min_frames} frames, got {len(frames)}"
    assert all(isinstance(f, Frame) for f in frames)
    stamps = [f.stamp_ns for f in frames]
    assert stamps == sorted(stamps), "frames are not in time order"
    return frames


class _FakePlugin:
    """A plugin object registering the fakes, for ``Registry.load(extra=[("fakes", fake_plugin)])``."""

    @hookimpl
    def register_backbones(self, register: Register) -> None:
        register(FakeBackbone)

    @hookimpl
    def register_sinks(self, register: Register) -> None:
        register(RecordingSink)


fake_plugin = _FakePlugin()
