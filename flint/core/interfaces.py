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

from flint.core.corridor import Corridor, above_horizon, driven_corridor
from flint.core.errors import FrameError, SourceError
from flint.core.robot import RobotGeometry
from flint.core.trajectory import Trajectory
from flint.core.types import Costmap, Estimate, FeatureGrid, Frame, PatchLabels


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

    @property
    def own_threads(self) -> bool:
        """Whether the forward runs on a thread pool of its own (OpenVINO, ONNX Runtime)
        rather than torch's: then torch's threads only preprocess and run the heads."""
        return False

    def preprocess(self, images: Sequence[np.ndarray]) -> torch.Tensor:
        """Resize and normalise ``(H, W, 3)`` uint8 RGB images into a ``(B, 3, H', W')`` batch.

        Downscaling is antialiased (bilinear with a widened kernel, as PIL does), on the uint8
        pixels; the normalisation ``(x / 255 - mean) / std`` is one multiply-add.
        """
        if not images:
            raise FrameError("preprocess needs at least one image")
        size = tuple(self.input_size)
        resized = [resize_rgb(img, size) for img in images]
        batch = resized[0] if len(resized) == 1 else torch.cat(resized)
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

    ``future`` holds the robot's base poses in odom from the frame's stamp to stamp + the
    strategy's ``horizon_s`` (the driven corridor), when the source knows them; ``robot`` is the
    running gear that drove them. ``exclude`` marks pixels no strategy may label (the vehicle's
    own hood, fitted per run). The corridor is computed once and shared by every strategy.
    """

    frame: Frame
    grid_shape: tuple[int, int]
    features: FeatureGrid | None = None
    future: Trajectory | None = None
    robot: RobotGeometry = field(default_factory=RobotGeometry)
    exclude: np.ndarray | None = None
    _corridor: Corridor | None = field(default=None, repr=False)
    _horizon: np.ndarray | None = field(default=None, repr=False)

    @property
    def corridor(self) -> Corridor:
        """The driven corridor of this frame over ``future`` (needs the frame's pose)."""
        if self._corridor is None:
            frame = self.frame
            if self.future is None or frame.T_odom_base is None:
                raise FrameError("the driven corridor needs the frame's pose and its future poses")
            self._corridor = driven_corridor(
                frame.camera, frame.T_base_camera, frame.T_odom_base, self.future.poses, self.robot
            )
        return self._corridor

    @property
    def excluded(self) -> np.ndarray:
        """(H, W) bool: pixels above the horizon (sky) or on the excluded hood."""
        if self._horizon is None:  # computed once per frame, whichever strategies ask
            self._horizon = above_horizon(self.frame.camera, self.frame.T_base_camera)
        return self._horizon if self.exclude is None else self._horizon | self.exclude


class LabelStrategy(Plugin):
    """Turns a frame (with the future trajectory, features or a segmenter it declares) into
    patch labels.

    A strategy whose ``Config`` has ``horizon_s`` > 0 is handed ``sample.future`` over that
    horizon; ``needs_features`` asks for the frame's feature grid; ``needs_segmenter`` means its
    ``Config.segmenter`` names a registered :class:`Segmenter`, which the command builds from
    the registry and hands over with :meth:`bind_segmenter`. A strategy that ``fits`` learns
    something over a sample of the dataset's feature grids first (:meth:`fit`); what it learnt
    (:meth:`state`) is saved with the labels and restored with :meth:`load_state`.
    """

    needs_features: ClassVar[bool] = False
    needs_segmenter: ClassVar[bool] = False
    fits: ClassVar[bool] = False

    def __init__(self, config: Any = None) -> None:
        super().__init__(config)
        self.segmenter: Segmenter | None = None

    @property
    def horizon_s(self) -> float:
        """Seconds of future driving the strategy looks at (0: none)."""
        return float(getattr(self.config, "horizon_s", 0.0) or 0.0)

    @property
    def needs_trajectory(self) -> bool:
        return self.horizon_s > 0

    @property
    def segmenter_name(self) -> str | None:
        """The registered segmenter this strategy asks for, if any."""
        return str(self.config.segmenter) if self.needs_segmenter else None

    def bind_segmenter(self, segmenter: Segmenter) -> None:
        self.segmenter = segmenter

    def fit(self, features: torch.Tensor) -> None:
        """Learn over a sample ``(N, D, h, w)`` of the dataset's feature grids (``fits`` only)."""

    def state(self) -> dict[str, torch.Tensor]:
        """What :meth:`fit` learnt, as tensors saved with the labels ({} when nothing)."""
        return {}

    def load_state(self, state: dict[str, torch.Tensor]) -> None:
        """Restore what :meth:`state` returned."""

    @abstractmethod
    def label(self, sample: LabelSample) -> PatchLabels:
        """Patch labels ``(h, w)`` for ``sample.grid_shape``: 1 traversable, 0 not, -1 abstain."""


@dataclass(frozen=True)
class TextPrompt:
    """Find every instance of a noun phrase ("dirt trail")."""

    text: str

    @property
    def name(self) -> str:
        return self.text


@dataclass(frozen=True)
class PointPrompt:
    """Find the instance under (x, y) pixel points; ``positive`` marks each as in (1) or out (0)."""

    name: str
    points: tuple[tuple[float, float], ...]
    positive: tuple[int, ...] = ()


@dataclass(frozen=True)
class BoxPrompt:
    """Find the instance inside a pixel box (x0, y0, x1, y1)."""

    name: str
    box: tuple[float, float, float, float]


@dataclass(frozen=True, eq=False)
class MaskPrompt:
    """Refine or find the instance covered by an (H, W) bool mask."""

    name: str
    mask: np.ndarray


Prompt = TextPrompt | PointPrompt | BoxPrompt | MaskPrompt


def as_prompt(prompt: Prompt | str) -> Prompt:
    """A plain string is a text prompt."""
    return TextPrompt(prompt) if isinstance(prompt, str) else prompt


@dataclass
class InstanceMask:
    """One segment: a boolean (H, W) mask, the name of the prompt that found it and a score."""

    mask: np.ndarray
    label: str
    score: float


class Segmenter(Plugin):
    """Prompted instance segmentation, as used by mask-propagation label strategies.

    ``upper_bound`` marks a segmenter that reads ground truth (the simulator's oracle): every
    output made with it says so.
    """

    upper_bound: ClassVar[bool] = False

    @abstractmethod
    def segment(self, frame: Frame, prompts: Sequence[Prompt | str]) -> list[InstanceMask]:
        """Instance masks of a frame's (H, W, 3) image for each prompt (strings are text)."""


class Planner(Plugin):
    """A path on a costmap from a start towards a goal (the arena's planner, a robot's local one).

    Costs follow ``nav_msgs/OccupancyGrid``: 0 free … 100 lethal, -1 unknown; how a planner
    weighs unknown cells and where it draws the lethal line is its own configuration.
    """

    @abstractmethod
    def plan(
        self, costmap: Costmap, start_xy: np.ndarray, goal_xy: np.ndarray
    ) -> np.ndarray | None:
        """``(N, 2)`` xy points in the costmap's frame from ``start_xy`` towards ``goal_xy``.

        The path ends at the goal when the goal is inside the costmap and reachable, otherwise
        at the reachable cell that brings the robot closest to it. None when the start is
        outside the costmap or nothing around it is passable.
        """


class CostmapSink(Plugin):
    """Receives every estimate of a run; a context manager that opens and closes its output."""

    def open(self) -> None:
        """Acquire the output (file, publisher); called once before the first write."""

    def preflight(self) -> None:
        """Raise the problems :meth:`open` would find without acquiring anything (an output
        path that cannot be written), so a command reports them before it loads the backbone.
        Default: none."""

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

    def preflight(self) -> None:
        """Raise the whole-source problems found without reading frames (a missing log, no such
        topic), so a command reports them before it loads the backbone (seconds to a minute
        for a first compile). :meth:`frames` still checks everything itself. Default: none."""

    def future(self, stamp_ns: int, horizon_s: float, step_s: float = 0.05) -> Trajectory:
        """The robot's base poses in odom from ``stamp_ns`` over ``horizon_s`` (offline sources
        that hold the whole log; raises :class:`~flint.core.errors.SkipFrame` when the log ends
        first). Live sources cannot look ahead."""
        raise SourceError(
            f"the {self.name} source cannot look {horizon_s} s ahead: label strategies that need "
            "the driven future run on recorded logs (flint label source=bag)"
        )

    def odometry(self) -> Trajectory | None:
        """The whole log's base poses in odom, where the source holds them (offline sources)."""
        return None

    def expected_frames(self) -> int | None:
        """How many frames the source will deliver at most, where it knows (a progress bar's
        total); None for live sources and unindexed logs."""
        return None

    @property
    def robot_geometry(self) -> RobotGeometry | None:
        """The robot geometry the log records, None when it records none."""
        return None

    def close(self) -> None:
        """Release files or subscriptions."""
