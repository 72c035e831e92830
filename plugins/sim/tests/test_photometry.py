"""The camera's photometrics: deterministic per seed, RGB only, off means the renderer's image."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from flint_sim.config import CameraConfig
from flint_sim.photometry import (
    Photometry,
    add_noise,
    apply_gains,
    filter_texels,
    motion_blur,
    to_uint8,
)
from flint_sim.render import camera_streams
from flint_sim.simulation import CameraSample, Simulation

#: Every appearance effect off: frames must be the renderer's colours with sky and haze only.
ALL_OFF = {
    "photometrics": False,
    "shadows": False,
    "wet_reflections": False,
    "texture_filter": 0.0,
}


def _frames(world, seed: int, seconds: float = 0.5, **camera) -> list:
    cfg = CameraConfig(width=96, height=51, **camera)
    with Simulation(world, seed, camera=cfg) as sim:
        return [s.rendered for s in sim.run(seconds) if isinstance(s, CameraSample)]


def test_effects_off_give_the_old_deterministic_image_path(world) -> None:
    cfg = CameraConfig(width=96, height=51, **ALL_OFF)
    with Simulation(world, 1, camera=cfg) as sim:
        for _ in sim.run(1.0, render=False):
            pass
        framed = sim.render().rendered
        from flint_sim.render import lighting_at

        light = lighting_at(sim.light, sim.light_phase, sim.time_s)
        plain = sim.rig.render(sim.robot.T_world_base(), light)
        again = sim.render().rendered
    np.testing.assert_array_equal(framed.rgb, plain.rgb)
    np.testing.assert_array_equal(framed.rgb, again.rgb)
    np.testing.assert_array_equal(framed.semantic, plain.semantic)


def test_photometrics_change_rgb_only(world) -> None:
    styled = _frames(world, 2)
    plain = _frames(world, 2, **ALL_OFF)
    assert len(styled) == len(plain) >= 4
    for a, b in zip(styled, plain, strict=True):
        assert (a.rgb != b.rgb).mean() > 0.5
        for name in ("semantic", "instance", "traversable", "depth_m"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_equal_seeds_give_identical_frames_and_other_seeds_do_not(world) -> None:
    a, b, c = _frames(world, 3), _frames(world, 3), _frames(world, 4)
    assert all(np.array_equal(x.rgb, y.rgb) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0].rgb, c[0].rgb)
    assert not np.array_equal(a[1].rgb, a[2].rgb), "noise differs from frame to frame"


def test_exposure_and_white_balance_stay_within_their_ranges() -> None:
    cfg = CameraConfig(exposure_ev=[-0.5, 0.5], exposure_drift_ev=0.2, white_balance=0.1)
    seen = []
    for seed in range(20):
        photo = Photometry.draw(cfg, camera_streams(np.random.SeedSequence(seed))[0])
        for t in np.linspace(0, 120, 25):
            g = photo.gains(cfg, float(t))
            assert 2**-0.7 - 1e-6 <= g[1] <= 2**0.7 + 1e-6
            rb = g[[0, 2]] / g[1]
            assert (np.abs(rb - 1) <= 0.1 + cfg.white_balance_drift + 0.01).all()
            seen.append(g)
    seen = np.array(seen)
    assert np.ptp(seen[:, 1]) > 0.5 and np.ptp(seen[:, 0] / seen[:, 1]) > 0.1


def test_exposure_drifts_slowly_within_a_log() -> None:
    cfg = CameraConfig()
    photo = Photometry.draw(cfg, np.random.default_rng(0))
    g = np.array([photo.gains(cfg, t)[1] for t in np.arange(0, 60, 0.1)])
    assert np.abs(np.diff(np.log2(g))).max() < 0.01, "at most 0.01 EV per frame"
    assert np.ptp(np.log2(g)) > 0.1, "but it does drift"
    np.testing.assert_allclose(apply_gains(np.ones((2, 2, 3), np.float32), g[:3])[0, 0], g[:3])


def test_noise_grows_with_brightness_and_is_clipped_to_uint8() -> None:
    cfg = CameraConfig(width=128, height=64, shot_noise=0.2, read_noise=2.0)
    bank = Photometry.draw(cfg, np.random.default_rng(0)).noise_bank
    rng = np.random.default_rng(1)
    std = {}
    for level in (20.0, 200.0):
        img = np.full((64, 128, 3), level, np.float32)
        std[level] = float(add_noise(img, cfg, bank, rng).std())
    expected = np.sqrt((0.2 * 200 + 4) / (0.2 * 20 + 4))
    assert std[200.0] / std[20.0] == pytest.approx(expected, rel=0.1)
    out = to_uint8(add_noise(np.full((64, 128, 3), 254.0, np.float32), cfg, bank, rng))
    assert out.dtype == np.uint8 and out.max() == 255
    quiet = CameraConfig(shot_noise=0.0, read_noise=0.0)
    img = np.full((4, 4, 3), 9.0, np.float32)
    assert add_noise(img, quiet, bank, rng) is img


def _stripes(h: int = 120, w: int = 64) -> np.ndarray:
    img = np.zeros((h, w, 3), np.float32)
    img[::2] = 200.0
    return img


def test_motion_blur_streaks_near_rows_when_driving_only() -> None:
    cfg = CameraConfig(width=64, height=120, hfov_deg=80.0, shutter_s=0.02)
    img = _stripes()
    assert motion_blur(img, cfg, (0.3, 0.0, 0.8), 20.0) is img, "slow: no blur"
    fast = motion_blur(img, cfg, (2.0, 0.0, 0.8), 20.0)
    assert np.array_equal(fast[:40], img[:40]), "rows near the horizon barely move"
    assert fast[-20:].std() < 0.5 * img[-20:].std(), "near rows stream vertically"
    turning = motion_blur(np.ascontiguousarray(img.transpose(1, 0, 2)), cfg, (0, 3.0, 0.8), -1e3)
    assert turning.std() < 0.5 * img.std(), "yaw blurs sideways"


def test_texel_filter_softens_far_and_near_ground_only() -> None:
    rng = np.random.default_rng(0)
    img = rng.uniform(0, 255, (60, 80, 3)).astype(np.float32)
    depth = np.full((60, 80), 3.5, np.float32)
    depth[:20], depth[40:] = 30.0, 1.0
    ground = np.ones((60, 80), bool)
    ground[40:, 40:] = False  # e.g. the robot's hood: close, but not ground
    out = filter_texels(img, depth, ground, 0.6)
    assert out[:20].std() < 0.8 * img[:20].std() and out[40:, :40].std() < 0.8 * img[40:].std()
    np.testing.assert_array_equal(out[25:35], img[25:35])
    np.testing.assert_array_equal(out[45:, 45:], img[45:, 45:])
    assert filter_texels(img, depth, ground, 0.0) is img
    assert cv2.absdiff(out, img).max() > 0
