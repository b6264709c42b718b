"""Depth sensor models applied to the rendered (exact) depth.

- `kinect` (structured light, after Nguyen et al. 2012 and Khoshelham & Elberink 2012):
  axial noise sigma(z) = 1.5 mm + 1.9 mm * (z - 0.4 m)^2 (z in m), disparity quantisation
  (1/8 px steps with f*b = 580 px * 0.075 m, so depth steps grow with z^2), no return at depth
  discontinuities (a pixel next to a jump of > 3 % of its depth) and at grazing angles
  (surface normal more than 78 deg from the viewing ray), plus 0.5 % random dropouts.
- `stereo` (active stereo, RealSense-like): disparity noise sigma 0.08 px with f*b = 615 px
  * 0.05 m (sigma_z = z^2 * 0.08 / (f*b)), no return in the band left of every foreground
  edge that the second camera cannot see (width = disparity difference), and at grazing
  angles; 0.2 % random dropouts.

Labels are computed from the exact render; only the depth image written is noisy.
"""

from __future__ import annotations

import numpy as np

from datagen.geometry.camera import pixel_rays

MODELS = ("none", "kinect", "stereo")


def _normals_cos(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """|cos| of the angle between the surface normal and the viewing ray per pixel."""
    h, w = depth.shape
    pts = pixel_rays(K, w, h) * depth[..., None]
    dx = np.gradient(pts, axis=1)
    dy = np.gradient(pts, axis=0)
    n = np.cross(dx, dy)
    n /= np.linalg.norm(n, axis=-1, keepdims=True) + 1e-12
    rays = pts / (np.linalg.norm(pts, axis=-1, keepdims=True) + 1e-12)
    return np.abs((n * rays).sum(-1))


def _edges(depth: np.ndarray, rel: float) -> np.ndarray:
    valid = depth > 0
    big = np.zeros_like(valid)
    for axis in (0, 1):
        d = np.abs(np.diff(depth, axis=axis))
        thr = rel * np.minimum(np.take(depth, range(depth.shape[axis] - 1), axis=axis),
                               np.take(depth, range(1, depth.shape[axis]), axis=axis))
        jump = (d > thr)
        if axis == 0:
            big[:-1] |= jump
            big[1:] |= jump
        else:
            big[:, :-1] |= jump
            big[:, 1:] |= jump
    return big & valid


def apply(depth: np.ndarray, K: np.ndarray, model: str, rng: np.random.Generator) -> np.ndarray:
    """Noisy copy of `depth` (metres, 0 = no return) under sensor `model`."""
    if model == "none":
        return depth
    z = depth.astype(np.float64)
    valid = z > 0
    out = np.zeros_like(z)
    cos = _normals_cos(np.where(valid, z, np.nan), K)
    grazing = ~(np.nan_to_num(cos, nan=0.0) > np.cos(np.radians(78)))
    if model == "kinect":
        fb = 580.0 * 0.075
        sigma = 0.0015 + 0.0019 * (z - 0.4) ** 2
        noisy = z + rng.normal(size=z.shape) * sigma
        disp = fb / np.maximum(noisy, 1e-6)
        disp = np.round(disp * 8) / 8  # 1/8 px subpixel steps
        out = fb / np.maximum(disp, 1e-6)
        lost = _edges(z, 0.03) | grazing | (rng.random(z.shape) < 0.005)
    elif model == "stereo":
        fb = 615.0 * 0.05
        disp = fb / np.maximum(z, 1e-6) + rng.normal(size=z.shape) * 0.08
        out = fb / np.maximum(disp, 1e-6)
        # occlusion band: seen by this camera, hidden from the second one (baseline to the
        # right): a nearer point to the right lands left of it in the second image
        d_true = np.where(valid, fb / np.maximum(z, 1e-6), 0.0)
        x_r = np.where(valid, np.arange(z.shape[1])[None, :] - d_true, np.inf)
        right_min = np.minimum.accumulate(x_r[:, ::-1], axis=1)[:, ::-1]
        right_min = np.concatenate([right_min[:, 1:], np.full((z.shape[0], 1), np.inf)], 1)
        shadow = right_min < x_r - 0.5
        lost = (shadow & valid) | grazing | (rng.random(z.shape) < 0.002)
    else:
        raise ValueError(f"unknown depth noise model {model!r} (choose from {MODELS})")
    out = np.where(valid & ~lost, out, 0.0)
    return out.astype(np.float32)
