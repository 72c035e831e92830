"""Backbone.preprocess: antialiased uint8 resize and one multiply-add normalisation."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest
import torch

from flint.core.errors import FrameError
from flint.core.interfaces import resize_rgb
from flint.testing import FakeBackbone


def _smooth_image(height: int, width: int, seed: int = 0) -> np.ndarray:
    noise = np.random.default_rng(seed).uniform(0, 255, (height, width, 3)).astype(np.uint8)
    return cv2.GaussianBlur(noise, (0, 0), 3)


def test_downscale_matches_area_resampling_within_a_grey_level() -> None:
    image = _smooth_image(720, 1280)
    ours = resize_rgb(image, (256, 320))[0].permute(1, 2, 0).numpy().astype(np.float32)
    area = cv2.resize(image, (320, 256), interpolation=cv2.INTER_AREA).astype(np.float32)
    assert ours.shape == area.shape
    assert np.abs(ours - area).mean() < 0.5
    assert np.abs(ours - area).max() <= 3


def test_downscale_is_antialiased_unlike_nearest_sampling() -> None:
    stripes = np.zeros((64, 64, 3), dtype=np.uint8)
    stripes[:, ::2] = 255  # one-pixel stripes: a 4x downscale must average them to grey
    out = resize_rgb(stripes, (16, 16)).float()
    assert torch.all((out - 127.5).abs() < 12)  # point sampling would give 0 or 255


def test_same_size_image_is_passed_through_unchanged() -> None:
    image = _smooth_image(96, 128)
    out = resize_rgb(image, (96, 128))
    assert out.shape == (1, 3, 96, 128) and out.dtype == torch.uint8
    assert np.array_equal(out[0].permute(1, 2, 0).numpy(), image)


class _ImageNetBackbone(FakeBackbone):
    mean = (0.485, 0.456, 0.406)
    std = (0.229, 0.224, 0.225)


def test_normalisation_is_mean_std_in_unit_range() -> None:
    backbone = _ImageNetBackbone()
    h, w = backbone.input_size
    image = _smooth_image(h, w)
    batch = backbone.preprocess([image, image[::-1].copy()])
    assert batch.shape == (2, 3, h, w) and batch.dtype == torch.float32
    rgb = torch.from_numpy(image).permute(2, 0, 1).float() / 255.0
    mean = torch.tensor([0.485, 0.456, 0.406]).view(3, 1, 1)
    std = torch.tensor([0.229, 0.224, 0.225]).view(3, 1, 1)
    assert torch.allclose(batch[0], (rgb - mean) / std, atol=1e-5)
    assert torch.allclose(batch[1], (rgb.flip(1) - mean) / std, atol=1e-5)


def test_empty_and_read_only_inputs() -> None:
    backbone = FakeBackbone()
    with pytest.raises(FrameError, match="at least one image"):
        backbone.preprocess([])
    image = _smooth_image(*backbone.input_size)
    image.flags.writeable = False  # e.g. a view of a message buffer
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert backbone.preprocess([image]).shape[0] == 1


@pytest.mark.parametrize(
    ("image", "message"),
    [
        (np.zeros((96, 128), np.uint8), r"\(H, W, 3\) uint8"),
        (np.zeros((96, 128, 4), np.uint8), "4 channels"),
        (np.zeros((96, 128, 3), np.float32), "float32"),
    ],
)
def test_images_that_are_not_rgb8_are_a_frame_error(image: np.ndarray, message: str) -> None:
    with pytest.raises(FrameError, match=message):
        FakeBackbone().preprocess([image])
