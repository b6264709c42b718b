"""Camera-sensor augmentations of a colour image (DR): exposure, defocus or motion blur,
shot and read noise, JPEG quality — each drawn per view and reported."""

from __future__ import annotations

import cv2
import numpy as np

from datagen.render.materials import to_linear


def sensor_effects(rgb: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """(augmented RGB uint8, the parameters drawn). Labels are untouched: blur only
    spreads colour, as a real lens does."""
    info: dict = {}
    lin: np.ndarray = to_linear(rgb)
    ev = float(rng.uniform(-0.7, 0.7))  # exposure in stops
    lin = lin * 2.0 ** ev
    info["exposure_ev"] = round(ev, 3)
    kind = ("none", "defocus", "motion")[int(rng.integers(3))]
    info["blur"] = kind
    if kind == "defocus":
        sigma = float(rng.uniform(0.3, 1.5))
        lin = cv2.GaussianBlur(lin, (0, 0), sigma)
        info["blur_px"] = round(sigma, 3)
    elif kind == "motion":
        length = int(rng.integers(2, 8))
        line = np.zeros((length, length), np.float32)
        line[length // 2, :] = 1.0 / length
        angle = float(rng.uniform(0, 180))
        M = cv2.getRotationMatrix2D(((length - 1) / 2, (length - 1) / 2), angle, 1.0)
        kernel = np.asarray(cv2.warpAffine(line, M, (length, length)), np.float32)
        kernel /= max(float(kernel.sum()), 1e-6)
        lin = cv2.filter2D(lin, -1, kernel)
        info["blur_px"], info["blur_angle_deg"] = length, round(angle, 1)
    # shot noise (variance ~ signal) and read noise, in linear light
    shot, read = float(rng.uniform(0.0, 0.004)), float(rng.uniform(0.0, 0.003))
    sd = np.sqrt(np.clip(lin, 0, None) * shot + read ** 2)
    lin = lin + rng.standard_normal(lin.shape).astype(np.float32) * sd
    info["shot_noise"], info["read_noise"] = round(shot, 5), round(read, 5)
    out = (np.clip(lin, 0, 1) ** (1 / 2.2) * 255 + 0.5).astype(np.uint8)
    q = int(rng.integers(40, 96))
    ok, buf = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, q])
    decoded = cv2.imdecode(buf, cv2.IMREAD_COLOR) if ok else None
    if decoded is None:
        raise RuntimeError("JPEG round trip of a sensor augmentation failed")
    out = np.ascontiguousarray(decoded[..., ::-1])
    info["jpeg_quality"] = q
    return out, info
