"""What the camera does to the light after the renderer: exposure, white balance, motion blur,
filtering of distant texels and sensor noise (RGB only: ground truth is never touched).

Real logs differ in exposure and colour balance from log to log and drift within one, blur when
the robot moves and carry noise that grows with brightness; without that, a model can key on
absolute pixel values. Every draw comes from the camera's own seeded stream (per-log values
once, then per-frame noise offsets), so equal seeds still give byte-identical frames.

Costs at 512 x 272 (best of 40 frames on a shared 2-core Xeon, the renderer itself taking
150-200 ms): all effects together 7-10 ms a frame, of which the texel filter 2-3 ms, exposure,
white balance, motion blur and noise 2 ms, shadows 0.5-2 ms, wet reflections under 1 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from flint_sim.config import CameraConfig

#: Periods (s) of the slow drifts: incommensurate, so exposure and colour do not beat together.
EXPOSURE_PERIODS_S = (37.0, 13.0)
WB_PERIOD_S = 53.0
#: Texel filter: texels (5.4 cm at 2048 px over 110 m) shrink below a pixel beyond about 4 m and
#: are several pixels wide within about 3 m.
FILTER_FAR_M, FILTER_RAMP_M, FILTER_SIGMA_PX = 4.0, 10.0, 0.8
FILTER_NEAR_M, NEAR_SIGMA_PX = 3.0, 2.0


@dataclass(frozen=True)
class Photometry:
    """One log's camera response: exposure level, white balance and the drift phases."""

    ev: float
    """Exposure offset of the log, in stops."""
    wb: np.ndarray
    """(3,) RGB gains of the log (green 1)."""
    phases: np.ndarray
    """(3,) drift phases: two for exposure, one for white balance."""
    noise_bank: np.ndarray
    """(2H, 2W, 3) float32 standard normal samples; frames read random windows of it."""

    @classmethod
    def draw(cls, cfg: CameraConfig, rng: np.random.Generator) -> Photometry:
        """Per-log values from the camera stream (drawn whether or not they are used, so
        switching one effect off does not reshuffle the others)."""
        lo, hi = cfg.exposure_ev if len(cfg.exposure_ev) == 2 else (0.0, 0.0)
        ev = float(rng.uniform(lo, hi))
        rb = rng.uniform(-1.0, 1.0, 2) * cfg.white_balance
        wb = np.array([1 + rb[0], 1.0, 1 + rb[1]], np.float32)
        phases = rng.uniform(0, 2 * np.pi, 3)
        bank = rng.standard_normal((2 * cfg.height, 2 * cfg.width, 3), dtype=np.float32)
        return cls(ev, wb, phases, bank)

    def gains(self, cfg: CameraConfig, t_s: float) -> np.ndarray:
        """(3,) RGB gains at sim time ``t_s``: exposure (level and drift) times white balance."""
        p1, p2 = EXPOSURE_PERIODS_S
        drift = np.sin(2 * np.pi * t_s / p1 + self.phases[0]) * 0.7
        drift += np.sin(2 * np.pi * t_s / p2 + self.phases[1]) * 0.3
        exposure = 2.0 ** (self.ev + cfg.exposure_drift_ev * drift)
        wobble = cfg.white_balance_drift * np.sin(2 * np.pi * t_s / WB_PERIOD_S + self.phases[2])
        wb = self.wb * np.array([1 + wobble, 1.0, 1 - wobble], np.float32)
        return (exposure * wb).astype(np.float32)


def apply_gains(img: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """Per-channel gains of a float32 (H, W, 3) image."""
    return cv2.transform(img, np.diag(gains).astype(np.float32))


def filter_texels(
    img: np.ndarray, depth: np.ndarray, ground: np.ndarray, strength: float
) -> np.ndarray:
    """Stand-in for the texture filtering the tiny renderer's nearest sampling lacks.

    Far pixels (texels smaller than a pixel, where nearest sampling aliases) blend in a mildly
    blurred copy, as mipmapping would; near ground (texels several pixels wide, where it shows
    blocks) blends in a wider blur, as bilinear magnification would. Obstacles and the robot
    close by stay sharp.
    """
    if strength <= 0:
        return img
    far = np.clip((depth - FILTER_FAR_M) / FILTER_RAMP_M, 0, 1)
    near = np.clip((FILTER_NEAR_M - depth) / FILTER_NEAR_M, 0, 1) * ground
    k = np.float32(strength)
    w_far, w_near = (far * k).astype(np.float32), (near * k).astype(np.float32)
    out = _blend_blurred(img, img, w_far, FILTER_SIGMA_PX)
    return _blend_blurred(out, img, w_near, NEAR_SIGMA_PX)


def _blend_blurred(out: np.ndarray, src: np.ndarray, w: np.ndarray, sigma: float) -> np.ndarray:
    """``out`` blended with ``src`` blurred by ``sigma``, only over the rows where ``w > 0``
    (far pixels sit in the upper rows, near ground in the lower ones: half the work)."""
    rows = np.flatnonzero(w.any(axis=1))
    if rows.size == 0:
        return out
    pad = int(np.ceil(3 * sigma))
    r0, r1 = int(rows[0]), int(rows[-1]) + 1
    a, b = max(r0 - pad, 0), min(r1 + pad, src.shape[0])
    blurred = cv2.GaussianBlur(src[a:b], (0, 0), sigma)[r0 - a : r1 - a]
    out = out.copy() if out is src else out
    out[r0:r1] = lerp(out[r0:r1], blurred, np.ascontiguousarray(w[r0:r1]))
    return out


def lerp(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``a + w (b - a)`` for float32 (H, W, 3) images and (H, W) weights (OpenCV: a few times
    faster than numpy's broadcasting over the channel axis)."""
    step = cv2.multiply(cv2.subtract(b, a), cv2.merge([w, w, w]))
    return cv2.add(a, step)


def motion_blur(
    img: np.ndarray,
    cfg: CameraConfig,
    flow: tuple[float, float, float],
    horizon_row: float,
) -> np.ndarray:
    """Blur along the image flow of the robot's motion during the shutter time.

    ``flow`` is (forward speed m/s, yaw rate rad/s, camera height m). Forward motion makes
    ground rows stream downwards faster the closer they are (``dv/dt = y² v / (f h)`` for a row
    ``y`` pixels below the horizon), so rows are blurred vertically in bands of equal kernel
    length; yaw shifts the whole image sideways (``du/dt = f ω``).
    """
    speed, yaw_rate, height = flow
    f = cfg.width / 2 / np.tan(np.radians(cfg.hfov_deg) / 2)
    if cfg.shutter_s <= 0 or max(abs(speed), abs(yaw_rate)) < cfg.motion_blur_min_speed_mps:
        return img
    out = img
    sideways = round(float(cfg.shutter_s * f * abs(yaw_rate)))
    if sideways >= 2:
        out = cv2.blur(out, (sideways, 1))
    rows = np.arange(img.shape[0], dtype=np.float64) - horizon_row
    length = np.round(cfg.shutter_s * np.clip(rows, 0, None) ** 2 * abs(speed) / (f * height))
    length = np.minimum(length, 15).astype(int)
    return _vertical_bands(out, length)


def _vertical_bands(img: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Vertical box blur of each row band with its own kernel length (>= 2 only)."""
    out = img.copy() if any(length >= 2) else img
    for k in np.unique(length[length >= 2]):
        rows = np.flatnonzero(length == k)
        r0, r1 = int(rows[0]), int(rows[-1]) + 1
        a, b = max(r0 - k, 0), min(r1 + k, img.shape[0])
        out[r0:r1] = cv2.blur(img[a:b], (1, int(k)))[r0 - a : r1 - a]
    return out


def add_noise(
    img: np.ndarray, cfg: CameraConfig, bank: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Shot and read noise (variance ``shot * I + read²``, in DN), from a random window of the
    pre-drawn normal bank, randomly flipped: per frame only four integers are drawn, about
    20x cheaper than drawing 3 normals per pixel."""
    if cfg.shot_noise <= 0 and cfg.read_noise <= 0:
        return img
    h, w = img.shape[:2]
    dy, dx, flip_y, flip_x = rng.integers(0, [h, w, 2, 2])
    window = bank[dy : dy + h, dx : dx + w]
    window = window[:: -1 if flip_y else 1, :: -1 if flip_x else 1]
    variance = np.maximum(img, 0) * np.float32(cfg.shot_noise) + np.float32(cfg.read_noise**2)
    return img + np.sqrt(variance) * window


def to_uint8(img: np.ndarray) -> np.ndarray:
    """Round and clip a float image to uint8."""
    return (img + np.float32(0.5)).clip(0, 255).astype(np.uint8)
