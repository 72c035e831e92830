"""Synthetic camera frames for ``flint bench``: no bag needed, and decoding is real work.

Frames are encoded once and decoded on every delivery through the same conversions a bag's
image topic goes through: JPEG (a ``CompressedImage`` topic, the default) or a raw ``bgr8`` /
``rgb8`` ``Image``, so the ``source`` stage measures a realistic decode. The images are smooth noise
under a sky-to-ground gradient: texture a backbone and a JPEG codec treat like a camera image,
not flat colour. The robot drives straight ahead at 1 m/s so the costmap rolls in odom.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import cv2
import numpy as np

from flint.core.errors import ConfigError
from flint.core.interfaces import FrameSource
from flint.core.types import Frame, forward_camera
from flint.io.ros_convert import decode_rgb, image_to_rgb
from flint.plugins.backbones.runtime import synthetic_image

JPEG_QUALITY = 90


def encode_jpeg(image: np.ndarray) -> bytes:
    """JPEG bytes of an RGB image (OpenCV stores BGR, as camera drivers publish)."""
    ok, buf = cv2.imencode(
        ".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]
    )
    if not ok:
        raise ValueError("OpenCV could not JPEG-encode the synthetic image")
    return bytes(buf)


def decode_jpeg(data: bytes) -> np.ndarray:
    """The RGB image of JPEG bytes."""
    rgb = decode_rgb(np.frombuffer(data, np.uint8))
    if rgb is None:
        raise ValueError("OpenCV could not decode the JPEG frame")
    return rgb


@dataclass
class SyntheticConfig:
    """Options of the synthetic camera."""

    image_size: list[int] = field(default_factory=lambda: [720, 1280])
    """[H, W] of the camera images (before the backbone resizes them)."""
    frames: int = 0
    """Frames delivered by one pass (0 = endless; ``Pipeline.run(max_frames=...)`` stops it)."""
    distinct: int = 4
    """Different images, delivered in turn (each decoded anew every time)."""
    encoding: str = "jpeg"
    """How frames arrive: jpeg (compressed, decoded every frame), or raw bgr8 / rgb8."""
    rate_hz: float = 15.0
    """Camera rate: spacing of the stamps and of the poses along the drive."""
    seed: int = 0


class SyntheticFrameSource(FrameSource):
    """Decodes pre-encoded synthetic JPEG frames of a forward camera on a driving robot."""

    name = "synthetic"
    Config = SyntheticConfig

    def __init__(self, config: SyntheticConfig | None = None) -> None:
        super().__init__(config)
        cfg = self.config
        if len(cfg.image_size) != 2 or min(cfg.image_size) < 16:
            raise ConfigError(f"image_size must be [H, W] of at least 16, got {cfg.image_size}")
        h, w = (int(v) for v in cfg.image_size)
        self.camera, self.T_base_camera = forward_camera(w, h)
        if cfg.encoding not in ENCODINGS:
            raise ConfigError(
                f"frame encoding must be one of {', '.join(ENCODINGS)}, got {cfg.encoding!r}"
            )
        self.images = [synthetic_image(h, w, cfg.seed + i) for i in range(max(1, cfg.distinct))]
        self._encoded = [_encode(img, cfg.encoding) for img in self.images]

    def frames(self) -> Iterator[Frame]:
        period_ns = round(1e9 / self.config.rate_hz)
        for i in itertools.count() if not self.config.frames else range(self.config.frames):
            image = _decode(self._encoded[i % len(self._encoded)])
            self.stats.delivered += 1
            yield Frame(
                i * period_ns,
                image,
                self.camera,
                self.T_base_camera,
                _pose(i / self.config.rate_hz),
                frame_id="camera_optical",
                seq=i,
            )


#: Frame encodings of the synthetic camera.
ENCODINGS = ("jpeg", "bgr8", "rgb8")


def _encode(image: np.ndarray, encoding: str) -> Any:
    """The frame as a bag would carry it: JPEG bytes, or a raw Image message's fields."""
    if encoding == "jpeg":
        return encode_jpeg(image)
    pixels = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if encoding == "bgr8" else image
    h, w = image.shape[:2]
    return SimpleNamespace(
        height=h, width=w, encoding=encoding, step=3 * w, data=pixels.reshape(-1).copy()
    )


def _decode(encoded: Any) -> np.ndarray:
    return decode_jpeg(encoded) if isinstance(encoded, bytes) else image_to_rgb(encoded)


def _pose(t: float) -> np.ndarray:
    """Driving straight along odom x at 1 m/s."""
    T = np.eye(4)
    T[0, 3] = t
    return T
