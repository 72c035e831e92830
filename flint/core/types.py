"""The typed values that flow between FLINT's stages.

Every arrow of the pipeline carries one of these dataclasses, never a tuple or a dict. They hold
plain numpy arrays and torch tensors, so the core stays free of ROS and file formats.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from flint.core.errors import FrameError


def _check_transform(name: str, T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise FrameError(f"{name} must be a 4x4 homogeneous transform, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise FrameError(f"{name} contains NaN or infinite values: {T.tolist()}")
    return T


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera: intrinsics K (3x3), image size and (optional) distortion coefficients.

    ``distortion`` follows ROS ``sensor_msgs/CameraInfo`` (``plumb_bob``: k1, k2, t1, t2, k3).
    """

    K: np.ndarray
    width: int
    height: int
    distortion: np.ndarray = field(default_factory=lambda: np.zeros(5))
    distortion_model: str = "plumb_bob"

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64).reshape(3, 3)
        if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise FrameError(
                f"camera intrinsics are invalid (focal lengths must be > 0): {K.tolist()}"
            )
        if self.width <= 0 or self.height <= 0:
            raise FrameError(f"camera size must be positive, got {self.width}x{self.height}")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "distortion", np.asarray(self.distortion, dtype=np.float64))

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> CameraModel:
        """A distortion-free camera with the given horizontal field of view, principal point centred."""
        f = 0.5 * width / np.tan(np.radians(hfov_deg) / 2)
        K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])
        return cls(K=K, width=width, height=height)

    def scaled(self, width: int, height: int) -> CameraModel:
        """The same camera after the image is resized to ``width`` x ``height``."""
        sx, sy = width / self.width, height / self.height
        K = self.K.copy()
        K[0] *= sx
        K[1] *= sy
        return CameraModel(K, width, height, self.distortion, self.distortion_model)


@dataclass
class Frame:
    """One camera image with everything needed to place its estimate on the ground.

    ``T_base_camera`` maps points from the camera optical frame (x right, y down, z forward) to
    ``base_link`` (x forward, y left, z up). ``T_odom_base`` is the robot pose, when known.
    ``ground_truth`` holds simulator-only channels (e.g. ``"semantic"``: (H, W) uint8).
    """

    stamp_ns: int
    image: np.ndarray
    camera: CameraModel
    T_base_camera: np.ndarray
    T_odom_base: np.ndarray | None = None
    frame_id: str = "camera"
    seq: int = 0
    ground_truth: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        img = self.image
        if not isinstance(img, np.ndarray) or img.dtype != np.uint8:
            dtype = getattr(img, "dtype", type(img).__name__)
            raise FrameError(f"frame image must be a uint8 numpy array, got {dtype}")
        if img.ndim != 3 or img.shape[2] != 3:
            raise FrameError(f"frame image must be H x W x 3 RGB, got shape {img.shape}")
        if (img.shape[1], img.shape[0]) != (self.camera.width, self.camera.height):
            raise FrameError(
                f"image is {img.shape[1]}x{img.shape[0]} but its camera_info says "
                f"{self.camera.width}x{self.camera.height}"
            )
        self.T_base_camera = _check_transform("T_base_camera", self.T_base_camera)
        if self.T_odom_base is not None:
            self.T_odom_base = _check_transform("T_odom_base", self.T_odom_base)


@dataclass
class FeatureGrid:
    """Dense patch features ``(B, D, h, w)`` and the id of the backbone that produced them."""

    features: torch.Tensor
    backbone_id: str

    def __post_init__(self) -> None:
        if self.features.ndim != 4:
            raise ValueError(
                f"features must be (B, D, h, w), got shape {tuple(self.features.shape)}"
            )

    @property
    def feature_dim(self) -> int:
        return int(self.features.shape[1])

    @property
    def grid_shape(self) -> tuple[int, int]:
        return int(self.features.shape[2]), int(self.features.shape[3])

    def __len__(self) -> int:
        return int(self.features.shape[0])


@dataclass
class PatchLabels:
    """Per-patch training labels ``(h, w)`` int8: 1 traversable, 0 not, -1 abstain."""

    labels: np.ndarray
    strategy: str

    def __post_init__(self) -> None:
        lab = np.asarray(self.labels)
        if lab.ndim != 2:
            raise ValueError(f"patch labels must be (h, w), got shape {lab.shape}")
        if not np.isin(lab, (-1, 0, 1)).all():
            raise ValueError("patch labels may only hold -1 (abstain), 0 and 1")
        self.labels = lab.astype(np.int8, copy=False)

    @property
    def positive_fraction(self) -> float:
        return float((self.labels == 1).mean())


@dataclass
class Costmap:
    """A 2-D grid in ROS ``nav_msgs/OccupancyGrid`` semantics.

    ``data`` is (rows, cols) int8 with 0 free … 100 lethal and -1 unknown; row index grows with
    y and column index with x of the grid frame, whose origin (cell (0, 0)'s outer corner) is
    ``origin_xyz`` rotated by ``origin_yaw`` in ``frame_id``.
    """

    data: np.ndarray
    resolution: float
    origin_xyz: tuple[float, float, float]
    origin_yaw: float
    frame_id: str
    stamp_ns: int

    def __post_init__(self) -> None:
        if self.data.dtype != np.int8 or self.data.ndim != 2:
            raise ValueError(
                f"costmap data must be a 2-D int8 array, got {self.data.dtype} {self.data.shape}"
            )

    @property
    def height(self) -> int:
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        return int(self.data.shape[1])

    @property
    def origin_quaternion(self) -> tuple[float, float, float, float]:
        """Origin orientation as (x, y, z, w), a rotation about z by ``origin_yaw``."""
        return (0.0, 0.0, float(np.sin(self.origin_yaw / 2)), float(np.cos(self.origin_yaw / 2)))


@dataclass
class Estimate:
    """What the pipeline produced for one frame: per-head patch probabilities and costmaps."""

    frame: Frame
    probabilities: dict[str, np.ndarray]
    costmaps: dict[str, Costmap]
    labels: dict[str, PatchLabels] = field(default_factory=dict)
    overlays: dict[tuple[str, int], np.ndarray] = field(default_factory=dict, repr=False)
    """Traversability overlays by (head, width; 0 = full), painted once and shared by every sink (see
    :func:`flint.core.overlay.head_overlay`)."""
    scaled_images: dict[int, np.ndarray] = field(default_factory=dict, repr=False)
    """The camera image scaled to a width, made once for every overlay painted at that width (see
    :func:`flint.core.overlay.camera_image`)."""


def forward_camera(
    width: int = 128,
    height: int = 96,
    *,
    hfov_deg: float = 90.0,
    height_m: float = 1.0,
    pitch_deg: float = 15.0,
) -> tuple[CameraModel, np.ndarray]:
    """A forward camera ``height_m`` above the ground, pitched down: (CameraModel, T_base_camera)."""
    cam = CameraModel.from_fov(width, height, hfov_deg)
    p = np.radians(pitch_deg)
    # optical axes in base_link: z_cam = forward tilted down, x_cam = -y_base, y_cam = down-ish
    z = np.array([np.cos(p), 0.0, -np.sin(p)])
    x = np.array([0.0, -1.0, 0.0])
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = [0.0, 0.0, height_m]
    return cam, T
