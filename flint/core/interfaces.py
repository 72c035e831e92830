"""The extension points of FLINT, as abstract base classes.

Each ABC declares its capabilities as attributes (``feature_dim``, ``patch_size``…) so the core
can check compatibility without string dispatch. Plugins subclass these; the registry rejects
anything that does not. A plugin class carries a ``Config`` dataclass: the registry builds it
from the Hydra node (unknown keys are an error) and passes it to ``__init__``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, ClassVar, Self

import numpy as np
import torch
import torch.nn.functional as F

from flint.core.errors import FrameError
from flint.core.types import Estimate, FeatureGrid, Frame, PatchLabels


@dataclass
class NoOptions:
    """A plugin without options."""


def resize_rgb(image: np.ndarray, size: tuple[int, ...]) -> torch.Tensor:
    """An ``(H, W, 3)`` uint8 image as a ``(1, 3, h, w)`` uint8 tensor of ``size`` (h, w).

    Antialiased bilinear on the uint8 pixels (torch's vectorised kernel): downscaling a
    1280x720 frame to 512x512 is about 3x faster than OpenCV's ``INTER_AREA`` and within about
    one grey level of it (tested); enlarging a smaller image is plain bilinear.
    """
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3:
        got = f"{image.dtype} {image.shape}" if isinstance(image, np.ndarray) else type(image)
        raise FrameError(f"backbones take (H, W, 3) uint8 RGB images, got {got}")
    if image.shape[2] != 3:
        raise FrameError(
            f"backbones take 3-channel RGB images, got {image.shape[2]} channels "
            "(convert grayscale / RGBA first, e.g. flint.io.ros_convert.image_to_rgb)"
        )
    pixels = np.ascontiguousarray(image) if image.flags.writeable else image.copy()
    nchw = torch.from_numpy(pixels).permute(2, 0, 1).unsqueeze(0)
    if tuple(image.shape[:2]) == tuple(size):
        return nchw.contiguous()
    return F.interpolate(nchw, size=tuple(size), mode="bilinear", antialias=True)


class Plugin(ABC):
    """Common base: a registered name and a ``Config`` dataclass of options.

    The registry constructs plugins as ``cls(config)`` with a validated ``Config`` instance;
    subclasses that override ``__init__`` call ``super().__init__(config)``.
    """

    name: ClassVar[str]
    Config: ClassVar[type] = NoOptions

    def __init__(self, config: Any = None) -> None:
        self.config = config if config is not None else self.Config()

    @classmethod
    def from_config(cls, config: Any) -> Plugin:
        """Build from a validated ``Config``; override for plugins made some other way (files)."""
        return cls(config)


class Backbone(Plugin):
    """A frozen image encoder: RGB images in, a dense ``(B, D, h, w)`` feature grid out.

    Subclasses set ``feature_dim`` (D), ``patch_size`` (input pixels per patch), ``input_size``
    ((H, W) the image is resized to) and ``mean``/``std`` (RGB normalisation in [0, 1] units),
    and implement :meth:`forward`. Images of any size are resized to ``input_size``.
    """

    feature_dim: int
    patch_size: int
    input_size: tuple[int, int]
    mean: tuple[float, float, float] = (0.485, 0.456, 0.406)
    std: tuple[float, float, float] = (0.229, 0.224, 0.225)

    @property
    def backbone_id(self) -> str:
        """Identifies the features: heads trained on one id only run on the same id."""
        return self.name

    @property
    def grid_shape(self) -> tuple[int, int]:
        return self.input_size[0] // self.patch_size, self.input_size[1] // self.patch_size

    def preprocess(self, images: Sequence[np.ndarray]) -> torch.Tensor:
        """Resize and normalise ``(H, W, 3)`` uint8 RGB images into a ``(B, 3, H', W')`` batch.

        Downscaling is antialiased (bilinear with a widened kernel, as PIL does), on the uint8
        pixels; the normalisation ``(x / 255 - mean) / std`` is one multiply-add.
        """
        if not images:
            raise FrameError("preprocess needs at least one image")
        size = tuple(self.input_size)
        batch = torch.cat([resize_rgb(img, size) for img in images])
        scale = torch.tensor([1.0 / (255.0 * s) for s in self.std]).view(1, 3, 1, 1)
        offset = torch.tensor([-m / s for m, s in zip(self.mean, self.std, strict=True)])
        out = torch.empty(batch.shape, dtype=torch.float32)
        torch.mul(batch, scale, out=out)
        return out.add_(offset.view(1, 3, 1, 1))

    @abstractmethod
    def forward(self, batch: torch.Tensor) -> torch.Tensor:
        """Encode a normalised ``(B, 3, H, W)`` batch into ``(B, D, H/p, W/p)`` features."""

    def encode(self, batch: torch.Tensor) -> FeatureGrid:
        """Encode a preprocessed ``(B, 3, H, W)`` batch in inference mode."""
        with torch.inference_mode():
            feats = self.forward(batch)
        return FeatureGrid(feats, self.backbone_id)

    def extract(self, images: Sequence[np.ndarray]) -> FeatureGrid:
        """Preprocess and encode ``(H, W, 3)`` uint8 RGB images."""
        return self.encode(self.preprocess(images))


class Head(Plugin):
    """Scores every patch of a feature grid: ``(B, D, h, w)`` features to ``(B, h, w)`` logits.

    ``backbone_id`` and ``feature_dim`` say which features the head was trained on; the pipeline
    refuses to run it on anything else.
    """

    backbone_id: str
    feature_dim: int
    strategy: str

    @abstractmethod
    def logits(self, features: torch.Tensor) -> torch.Tensor:
        """Per-patch logits ``(B, h, w)`` for features ``(B, D, h, w)``."""


@dataclass
class LabelSample:
    """What a label strategy sees for one frame.

    ``future_T_odom_base`` is (N, 4, 4): the robot's poses over the strategy's horizon after the
    frame (the driven corridor), when the source knows them.
    """

    frame: Frame
    grid_shape: tuple[int, int]
    features: FeatureGrid | None = None
    future_T_odom_base: np.ndarray | None = None


class LabelStrategy(Plugin):
    """Turns a frame (and, if declared, the future trajectory or features) into patch labels."""

    needs_trajectory: ClassVar[bool] = False
    needs_features: ClassVar[bool] = False

    @abstractmethod
    def label(self, sample: LabelSample) -> PatchLabels:
        """Patch labels ``(h, w)`` for ``sample.grid_shape``: 1 traversable, 0 not, -1 abstain."""


@dataclass
class InstanceMask:
    """One segment: a boolean (H, W) mask, the prompt that found it and a confidence."""

    mask: np.ndarray
    label: str
    score: float


class Segmenter(Plugin):
    """Text-prompted instance segmentation, as used by mask-propagation label strategies."""

    @abstractmethod
    def segment(self, image: np.ndarray, prompts: Sequence[str]) -> list[InstanceMask]:
        """Instance masks of an (H, W, 3) uint8 RGB image for each text prompt."""


class CostmapSink(Plugin):
    """Receives every estimate of a run; a context manager that opens and closes its output."""

    def open(self) -> None:
        """Acquire the output (file, publisher); called once before the first write."""

    @abstractmethod
    def write(self, estimate: Estimate) -> None:
        """Emit one frame's costmaps (and whatever else the sink shows)."""

    def close(self) -> None:
        """Flush and release the output; called once, also after an error."""

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


@dataclass
class SourceStats:
    """What a source delivered, skipped (by reason) and, for live sources, dropped."""

    delivered: int = 0
    dropped: int = 0
    skipped: Counter[str] = field(default_factory=Counter)

    def skip(self, reason: str) -> None:
        self.skipped[reason] += 1


class FrameSource(Plugin):
    """Yields frames in time order. Bad frames are skipped and counted, never fatal.

    ``live`` sources deliver only the newest frame when the consumer is slower than the sensor
    and count the rest in ``stats.dropped``.
    """

    live: ClassVar[bool] = False

    def __init__(self, config: Any = None) -> None:
        super().__init__(config)
        self.stats = SourceStats()

    @abstractmethod
    def frames(self) -> Iterator[Frame]:
        """Iterate over the usable frames."""

    def close(self) -> None:
        """Release files or subscriptions."""
