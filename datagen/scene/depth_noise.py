"""Depth sensor models applied to the exact (ray-cast) depth. Labels stay exact; only the
depth image written is a sensor's.

- `xtion` (and `kinect`: the same PrimeSense structured-light design, Kinect v1 and Asus
  Xtion share it): fitted to the real Asus Xtion depth of the YCB-Video clips in
  ../shared/data/ycbv_real (statistics in docs/formats.md and FACTS, `bench/depth_realism.py`
  prints ours beside them). The parameters and where each number comes from are in
  `STRUCTURED_LIGHT` below.
- `stereo` (active stereo, RealSense-like): disparity noise 0.08 px at the camera's own focal
  length with a 50 mm baseline (D435), no return in the band the second camera cannot see
  (on the baseline's side) and at grazing angles; 0.2 % random dropouts.

A sequence (the views of one static scene, a capture's frames) shares part of its noise:
`pattern` is a generator for the scene's fixed part (the same for every frame); the share
is the real frame-to-frame correlation.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from datagen.geometry.camera import pixel_rays

MODELS = ("none", "xtion", "kinect", "stereo")


@dataclass(frozen=True)
class StructuredLight:
    """A PrimeSense sensor registered to the colour camera (whose image the depth is in).
    Distances in metres, angles in degrees, pixels at 640 px image width (scaled to the
    camera's width). Fitted with `bench/depth_realism.py` to the real Xtion depth of
    ../shared/data/ycbv_real on object and table pixels (numbers quoted as "real")."""

    #: projector and IR camera on opposite sides of the colour camera (Xtion: projector on
    #: one side, IR camera ~2.5 cm on the other, 7.5 cm apart): the offsets of the shadows
    #: each casts into the colour image (bands fx * b * step(1/z) wide on either side of a
    #: depth edge), fitted to the real share of holes within 3 px of an edge (0.26; these
    #: shadows alone give 0.21, with the near-surface rim holes below 0.25)
    projector_m: float = 0.04
    ir_camera_m: float = -0.04
    #: block matching's erosion of both sides of a depth edge (px); 0 fits the real data
    #: once the shadows are there
    erosion_px: float = 0.0
    #: axial noise (1 sigma) at 1 m and its growth with distance (real: sigma ~ z^1.3-1.4;
    #: MAD after taking out the dataset's pose ramps 0.58 mm at 0.5-0.7 m, 1.14 mm at
    #: 0.9-1.2 m; ours 0.61, 1.26)
    sigma_1m: float = 0.0016
    sigma_power: float = 1.35
    #: growth with slant (real residual 1.5 mm at 40-60 deg, 4.1 mm at 70-80 deg; the gain
    #: also fits the real table's fine noise, 1.11 mm, seen at a slant)
    slant_gain: float = 1.5  # sigma *= 1 + gain * (1 / cos(slant) - 1), capped at 4x
    #: spatial correlation of the noise (real: 0.93 / 0.65 / 0.37 at 1 / 4 / 8 px; ours
    #: 0.91 / 0.59 / 0.21): a white share and two Gaussian-filtered shares (sigma in px),
    #: the rest the coarse one
    white_share: float = 0.05
    fine_share: float = 0.20
    fine_px: float = 2.5
    coarse_px: float = 9.0
    #: frame-to-frame correlation of the noise of a static scene (real: 0.69)
    frame_share: float = 0.69
    #: disparity quantisation: depth steps z^2 * step_per_m (real steps z^2 / 344 m), blended
    #: by the registration's resampling into the colour image (a Gaussian of smear_px: real
    #: values sit only weakly on the lattice, strength 0.049; ours 0.057), rounded to whole
    #: millimetres
    step_per_m: float = 1.0 / 344.0
    smear_px: float = 0.6
    round_m: float = 0.001
    #: holes away from edges (real: 0.7 % of object and table pixels, 96 % in blobs of
    #: 10 px or more; ours 0.8 %, 82 %): a smooth random field (sigma 4 px) thresholded at
    #: each pixel's hole
    #: probability, which grows with slant (real, all pixels: 5.2 % at 60-70 deg, 23 % at
    #: 70-80, 55 % above), specularity (metal can 5.3 %, glossy mug 7.6 %) and darkness
    #: (dark desk 6.9 %, white paper 0.55 %)
    blob_px: float = 4.0
    hole_base: float = 0.0003
    hole_specular: float = 0.02  # per unit of the material's specular level
    hole_dark: float = 0.015  # at linear albedo 0, falling to 0 at 0.06 (sRGB ~70)
    hole_slant_max: float = 0.55
    hole_slant_mid_deg: float = 87.0
    hole_slant_width_deg: float = 4.0
    #: block matching loses the near surface's rim at a depth step (more than 2 %): hole
    #: probability rim_max * exp(-d / rim_px) at d px from the step, on the near side.
    #: Fitted with bench/depth_realism.py (40 frames): the holes near depth edges by both of
    #: its definitions, (a) 0.450 real, 0.408 without the rim, 0.450 with it; (b) 0.255 real,
    #: 0.208 without, 0.246 with
    rim_max: float = 0.2
    rim_px: float = 1.5
    #: working range of the sensor (m)
    near_m: float = 0.4
    far_m: float = 4.5


STRUCTURED_LIGHT = StructuredLight()


@dataclass
class Surface:
    """What the hole model reads about each pixel's surface (from the shading)."""

    albedo: np.ndarray  # (H, W) linear luminance of the base colour, 0..1
    specular: np.ndarray  # (H, W) the material's specular level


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


def _gauss_field(rng: np.random.Generator, shape: tuple[int, int], sigma: float) -> np.ndarray:
    """Unit-variance Gaussian noise correlated over `sigma` pixels (white for sigma 0)."""
    f = rng.standard_normal(shape).astype(np.float32)
    if sigma <= 0:
        return f
    g = np.asarray(cv2.GaussianBlur(f, (0, 0), sigma, borderType=cv2.BORDER_REFLECT))
    return g / max(float(g.std()), 1e-9)


def shadow_band(depth: np.ndarray, fx: float, offset_m: float) -> np.ndarray:
    """Pixels a second viewpoint `offset_m` along the camera's x axis cannot see (its view
    of them is blocked by a nearer surface): a point at column u lands at u - fx * b / z
    there, and is hidden when a nearer point on the side of the baseline lands on or
    beyond it."""
    h, w = depth.shape
    valid = depth > 0
    if offset_m == 0:
        return np.zeros_like(valid)
    flip = offset_m < 0
    z = depth[:, ::-1] if flip else depth
    ok = valid[:, ::-1] if flip else valid
    d = np.where(ok, fx * abs(offset_m) / np.maximum(z, 1e-6), 0.0)
    x = np.where(ok, np.arange(w)[None, :] - d, np.inf)
    right_min = np.minimum.accumulate(x[:, ::-1], axis=1)[:, ::-1]
    right_min = np.concatenate([right_min[:, 1:], np.full((h, 1), np.inf)], 1)
    hidden = (right_min < x - 0.5) & ok
    return hidden[:, ::-1] if flip else hidden


def depth_edges(depth: np.ndarray, rel: float) -> np.ndarray:
    """Pixels on either side of a depth step of more than `rel` of the nearer depth."""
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


def near_rim(depth: np.ndarray, rel: float = 0.02, reach: float = 8.0
             ) -> tuple[np.ndarray, np.ndarray]:
    """(distance in px to the nearest pixel on the near side of a depth step of more than
    `rel`, whether each pixel belongs to that near surface: within `rel` of its depth).
    Distances beyond `reach` are inf."""
    h, w = depth.shape
    valid = depth > 0
    seed = np.zeros((h, w), bool)
    for axis in (0, 1):
        a = np.take(depth, range(depth.shape[axis] - 1), axis=axis)
        b = np.take(depth, range(1, depth.shape[axis]), axis=axis)
        both = (a > 0) & (b > 0)
        a_near = both & (b > a * (1 + rel))
        b_near = both & (a > b * (1 + rel))
        if axis == 0:
            seed[:-1] |= a_near
            seed[1:] |= b_near
        else:
            seed[:, :-1] |= a_near
            seed[:, 1:] |= b_near
    if not seed.any():
        return np.full((h, w), np.inf, np.float32), np.zeros((h, w), bool)
    dist, lab = cv2.distanceTransformWithLabels((~seed).astype(np.uint8), cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    ys, xs = np.nonzero(seed)  # labels number the seed pixels in row-major order
    z_seed = np.zeros(len(ys) + 1, np.float64)
    z_seed[1:] = depth[ys, xs]
    zn = z_seed[np.asarray(lab, np.intp)]
    mine = valid & (depth <= zn * (1 + rel)) & (dist <= reach)
    return np.where(dist <= reach, dist, np.inf).astype(np.float32), mine


def structured_light(depth: np.ndarray, K: np.ndarray, rng: np.random.Generator,
                     surface: Surface | None = None, pattern: np.random.Generator | None = None,
                     p: StructuredLight = STRUCTURED_LIGHT) -> np.ndarray:
    """The depth a PrimeSense sensor registered to this camera would give (metres, 0 = no
    return). `pattern`: the scene's fixed-noise generator (shared by its frames)."""
    z = depth.astype(np.float64)
    h, w = z.shape
    valid = (z > 0) & (z >= p.near_m) & (z <= p.far_m)
    scale = w / 640.0
    cos = np.nan_to_num(_normals_cos(np.where(z > 0, z, np.nan), K), nan=0.0)
    slant = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
    # noise: correlated in space, partly shared by the frames of a scene
    def field(g: np.random.Generator) -> np.ndarray:
        return (np.sqrt(p.white_share) * _gauss_field(g, (h, w), 0) +
                np.sqrt(p.fine_share) * _gauss_field(g, (h, w), p.fine_px * scale) +
                np.sqrt(1 - p.white_share - p.fine_share) *
                _gauss_field(g, (h, w), p.coarse_px * scale))
    noise = field(rng)
    if pattern is not None:
        noise = np.sqrt(p.frame_share) * field(pattern) + np.sqrt(1 - p.frame_share) * noise
    gain = np.minimum(1 + p.slant_gain * (1 / np.maximum(cos, 0.25) - 1), 4.0)
    out = z + noise * p.sigma_1m * np.maximum(z, 1e-6) ** p.sigma_power * gain
    # disparity quantisation (steps z^2 * step_per_m), smeared by registration, whole mm
    step = np.maximum(out, 1e-6) ** 2 * p.step_per_m
    out = np.round(out / step) * step
    # registration resamples the IR image into the colour camera's: a blend of neighbouring
    # quantised values (normalised over valid pixels, so nothing blends with "no return")
    ok = valid.astype(np.float32)
    num = cv2.GaussianBlur((out * valid).astype(np.float32), (0, 0), p.smear_px * scale)
    den = cv2.GaussianBlur(ok, (0, 0), p.smear_px * scale)
    out = np.where(den > 1e-3, num / np.maximum(den, 1e-3), 0.0).astype(np.float64)
    out = np.round(out / p.round_m) * p.round_m
    # edge shadows: the projector's and the IR camera's, and block-matching erosion
    fx = float(K[0, 0])
    lost = shadow_band(z * valid, fx, p.projector_m) | shadow_band(z * valid, fx, p.ir_camera_m)
    if p.erosion_px > 0:
        r = max(1, int(round(p.erosion_px * scale)))
        lost |= cv2.dilate(depth_edges(z, 0.02).astype(np.uint8),
                           np.ones((2 * r + 1, 2 * r + 1), np.uint8)) > 0
    # holes in blobs, by slant, specularity and darkness
    if surface is None:
        surface = Surface(np.full((h, w), 0.3, np.float32), np.full((h, w), 0.04, np.float32))
    p_mat = p.hole_base + p.hole_specular * surface.specular + \
        p.hole_dark * np.clip((0.06 - surface.albedo) / 0.06, 0, 1)
    p_slant = p.hole_slant_max / (1 + np.exp(-(slant - p.hole_slant_mid_deg) /
                                             p.hole_slant_width_deg))
    p_rim = np.zeros((h, w))
    if p.rim_max > 0:
        d_rim, on_rim = near_rim(z * valid, 0.02, 6 * p.rim_px * scale)
        p_rim = np.where(on_rim, p.rim_max * np.exp(-d_rim / (p.rim_px * scale)), 0.0)
    prob = np.clip(1 - (1 - p_mat) * (1 - p_slant) * (1 - p_rim), 1e-6, 1 - 1e-6)
    blobs = _gauss_field(rng, (h, w), p.blob_px * scale)
    from scipy.special import ndtri

    lost |= blobs > ndtri(1 - prob)
    return np.where(valid & ~lost, out, 0.0).astype(np.float32)


def apply(depth: np.ndarray, K: np.ndarray, model: str, rng: np.random.Generator,
          surface: Surface | None = None,
          pattern: np.random.Generator | None = None) -> np.ndarray:
    """Noisy copy of `depth` (metres, 0 = no return) under sensor `model`."""
    if model == "none":
        return depth
    if model in ("xtion", "kinect"):
        return structured_light(depth, K, rng, surface, pattern)
    if model != "stereo":
        raise ValueError(f"unknown depth noise model {model!r} (choose from {MODELS})")
    z = depth.astype(np.float64)
    valid = z > 0
    cos = _normals_cos(np.where(valid, z, np.nan), K)
    grazing = ~(np.nan_to_num(cos, nan=0.0) > np.cos(np.radians(78)))
    fb = float(K[0, 0]) * 0.05  # the camera's focal length, D435's 50 mm baseline
    disp = fb / np.maximum(z, 1e-6) + rng.normal(size=z.shape) * 0.08
    out = fb / np.maximum(disp, 1e-6)
    # the second camera sits to the right: a nearer point to the right hides a band left of
    # every foreground edge
    lost = shadow_band(z, float(K[0, 0]), 0.05) | grazing | (rng.random(z.shape) < 0.002)
    return np.where(valid & ~lost, out, 0.0).astype(np.float32)
