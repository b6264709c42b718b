"""Colour-camera models applied to a drawn colour image (any drawer: ray caster, Cycles,
pybullet), so a render looks like a capture of that camera. Labels and depth are untouched.

- `xtion`: the Asus Xtion's colour camera as YCB-Video recorded it, fitted with
  `bench/rgb_realism.py` to the real frames of ../shared/data/ycbv_real against renders of
  the same objects at the dataset's poses. Where each number comes from is in `ColourSensor`.

The camera's steps, in the order light meets them: the lens blurs and vignettes; the
auto exposure meters the scene and sets exposure time and gain; white balance (from the
scene's light, with the measured error) and the camera's colour cast; colour correction
(saturation); shot noise (and a read-noise floor, none for `xtion`) grown by the gain,
drawn per photosite of a Bayer mosaic and demosaiced, correlated across channels; clipping
at white; the BT.709 tone curve (a toe at black); sharpening; the YUV 4:2:2 stream (chroma
shared by each pair of columns) decoded to 8-bit RGB.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import cv2
import numpy as np

from datagen.render.lighting import TO_LINEAR
from datagen.render.shading import Lighting

MODELS = ("none", "xtion")
LUMA_LIN = np.array([0.2126, 0.7152, 0.0722], np.float32)  # Rec. 709 luminance, linear
#: BT.601 full-range RGB -> YCbCr (what the camera's YUV stream carries)
YCC = np.array([[0.299, 0.587, 0.114], [-0.168736, -0.331264, 0.5],
                [0.5, -0.418688, -0.081312]], np.float32)
YCC_INV = np.linalg.inv(YCC).astype(np.float32)


@dataclass(frozen=True)
class ColourSensor:
    """A colour camera's processing. Pixel sizes at 640 px image width (scaled to the
    camera's width). "Fitted": chosen so bench/rgb_realism.py's statistic of our renders of
    the 20 real frames it takes (10 per clip of ../shared/data/ycbv_real 0000 and 0001, the
    objects at their GT poses) comes within 25 % of the real frames'; the statistic and
    the real value are named with each parameter."""

    #: lens blur: Gaussian sigma (px) in linear light. Fitted with `sharpen_*`: the edge
    #: width 10-90 % at object silhouettes (real 1.43 px) and its overshoot (real 0.11)
    blur_px: float = 0.8
    #: the camera's sharpening of the processed image: D + amount * (D - G(sharpen_px) * D).
    #: Fitted with `blur_px`: the edge width 10-90 % at object silhouettes (real 1.43 px;
    #: ours 1.43), its overshoot (real 0.111; ours 0.112) and, with the demosaicing
    #: (`_demosaiced_noise`), the noise's correlation at 2 px (real -0.131; ours -0.16),
    #: which only a sharpening halo gives, and at 4 px (real 0.071; ours 0.055). (2.0 at 1.0 px
    #: gave an overshoot of 0.08 once the noise was refitted per clip. A 5 x 5 box at 1.2
    #: fitted the noise's correlation better, but lifted the highest frequencies less:
    #: background Laplacian variance 0.72 of real, against 0.83 with this.)
    sharpen_amount: float = 1.8
    sharpen_px: float = 1.2
    #: auto exposure, per view: the mean luma (8-bit BT.601) it brings an image to.
    #: Measured: the mean luma of clip 0001, whose room is bright enough for the exposure
    #: to settle, 142.7 over its 20 frames (137-146); clip 0000 stops at 88, held by its
    #: highlights (`ae_clip_share`). (155 was fitted against a flat table without paper or clutter;
    #: with render's backgrounds it clipped 0.106 of the pixels against the real 0.044.)
    ae_target: float = 143.0
    #: highlight protection: the exposure stops rising once this share of the pixels
    #: clips. Measured: clip 0000 (dark desk, white paper and labels) stays at mean luma 88
    #: with 0.077 of its pixels clipped in every frame (0.076-0.078 over 20 frames): its
    #: exposure stopped at the highlights, not at the mean; clip 0001 reaches the mean with
    #: 0.011 clipped. Without it a dark desk is lifted to mid-grey and paper and white
    #: labels blow out.
    ae_clip_share: float = 0.077
    #: the largest analog gain: assumed (a usual CMOS colour sensor's 8x; two clips cannot
    #: tell it apart from a longer exposure)
    ae_max_gain: float = 8.0
    #: the exposure a room's light calls for, relative to the longest at base gain:
    #: log-uniform from 1 to this; beyond `ae_max_gain` the image stays darker. Two
    #: measurements of the real clips: their noise is shot noise (its sigma in display
    #: values is flat across brightness, `noise_k`), whose variance grows with the gain, and
    #: clip 0000's sigma at luma 32-160 over clip 0001's, squared, is (12.03 / 4.25)^2 =
    #: 8.0: clip 0001 is a bright room at base gain, 0000 a dim one at the largest gain.
    #: And 0000's mean luma, 88: bench/rgb_realism.py draws 0000's frames at a mean luma of
    #: 87.4 with this (127 at 8, where only the highlight protection would darken them).
    room_exposure_max: float = 16.0
    #: white balance: the camera's white (linear RGB relative to green), and the log-normal
    #: error of its estimate of the light (R and B relative to G). Fitted: the grey-world
    #: colour of whole frames (linear mean R/G, B/G: real 1.24-1.51 and 0.93-1.11)
    cast: tuple[float, float, float] = (1.20, 1.0, 0.98)
    awb_error: tuple[float, float] = (0.02, 0.14)
    #: noise: the std of linear value v (0-1) in channel c is
    #: noise_k * sqrt(analog gain * channel_gain[c] * (v + noise_floor)): shot noise and a
    #: read-noise floor, both amplified by the gain (and the blue channel's white-balance
    #: gain). Fitted per clip (bench/rgb_realism.py, each clip in its camera state, on the
    #: plain tables): noise sigma in flat blocks at luma 32-96 / 96-160 / 160-224 is flat
    #: across brightness in the real frames, real 4.11 / 4.38 / 4.12 in clip 0001 (base
    #: gain) and 12.62 / 11.44 at luma 32-96 / 96-160 in clip 0000 (the largest gain).
    #: Flat in display values is what shot noise under the tone curve gives (the curve's
    #: slope falls as v^-0.55, the shot noise rises as v^0.5), so there is no read-noise
    #: floor to see: 0. Below luma 32, on the straight toe of `encode`, the noise falls
    #: (real 6.68 in 0000). (0.0055 with a floor of 0.6 had been fitted to the two clips
    #: pooled, whose sigma falls with brightness only because the bright blocks all come
    #: from the low-gain clip.)
    noise_k: float = 0.016
    noise_floor: float = 0.0
    channel_gain: tuple[float, float, float] = (1.0, 1.0, 4.5)
    #: correlation of the noise between channels (R-G, R-B, G-B; demosaicing that draws on
    #: the other channels, and colour correction, share noise between them). Fitted: the
    #: chroma share (real 0.442; ours 0.416). Its spatial correlation is the Bayer mosaic's
    #: demosaicing (`_demosaiced_noise`) and the sharpening, not a parameter.
    channel_corr: tuple[float, float, float] = (0.83, 0.40, 0.40)
    #: colour correction: chroma scaled about each pixel's luminance (linear RGB). Fitted:
    #: object saturation (real Lab chroma 34.5; the drawn image's is 45: this also absorbs
    #: the drawer's too vivid materials)
    saturation: float = 0.7
    #: natural vignetting: cos^power of the angle off the optical axis (the cos^4 law of a
    #: thin lens; not fitted)
    vignetting_power: float = 4.0


XTION = ColourSensor()


def drawn_lighting(lighting: Lighting, model: str, target: np.ndarray) -> Lighting:
    """The lighting a PR drawer draws with for camera `model`. `none`: the lighting itself
    (the drawn image is the picture). A camera model (`xtion`): the exposure lowered, when
    needed, so that a white surface at `target` facing every light stays under 1, the drawn
    8-bit image's white: the camera's auto exposure brings the image back up, and what
    clips is then what the camera clips, not what the drawer did. (At the scene's full
    light the drawer clipped 10 % of the pixels of bench/rgb_realism.py's 20 frames, and
    white paper under a key light 1 m away: its irradiance is intensity x (1.5 m / d)^2.)"""
    if model == "none":
        return lighting
    peak = float(np.max(lighting.ambient))
    for li in lighting.lights:
        d = float(np.linalg.norm(np.asarray(li.position) - np.asarray(target, np.float64)))
        peak += li.intensity * max(li.color) * min((li.reference_m / max(d, 1e-6)) ** 2, 4.0)
    return dataclasses.replace(lighting, exposure=lighting.exposure * min(1.0, 1.0 / peak))


def illuminant_of(lighting: Lighting) -> np.ndarray:
    """The light's colour (linear RGB, green 1) a white balance would estimate: the lights'
    colours weighted by intensity, plus the ambient term."""
    c = np.asarray(lighting.ambient, np.float64).copy()
    for light in lighting.lights:
        c += np.asarray(light.color, np.float64) * light.intensity
    return c / max(c[1], 1e-9)


#: bilinear demosaicing of an RGGB mosaic: each channel's samples spread to the pixels
#: between them (R and B on a 2 x 2 grid, G on a checkerboard)
_DEMOSAIC_RB = np.array([[1, 2, 1], [2, 4, 2], [1, 2, 1]], np.float32) / 4
_DEMOSAIC_G = np.array([[0, 1, 0], [1, 4, 1], [0, 1, 0]], np.float32) / 4


@functools.lru_cache(maxsize=8)
def _bayer_masks(h: int, w: int) -> np.ndarray:
    """(3, H, W) float32: where an RGGB mosaic samples R, G and B."""
    y, x = np.mgrid[0:h, 0:w]
    out = np.stack([(y % 2 == 0) & (x % 2 == 0), (y + x) % 2 == 1,
                    (y % 2 == 1) & (x % 2 == 1)]).astype(np.float32)
    out.flags.writeable = False
    return out


def _demosaic(mosaic: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32: an RGGB mosaic (H, W) demosaiced bilinearly. BORDER_REFLECT_101
    mirrors about the edge pixel, so the pixel past an edge is of the mosaic's colour
    there (plain REFLECT repeats the edge pixel: the wrong colour)."""
    masks = _bayer_masks(*mosaic.shape)
    return np.stack([np.asarray(cv2.filter2D(mosaic * masks[c], -1,
                                             _DEMOSAIC_G if c == 1 else _DEMOSAIC_RB,
                                             borderType=cv2.BORDER_REFLECT_101), np.float32)
                     for c in range(3)], -1)


def _demosaiced_noise(rng: np.random.Generator, h: int, w: int, p: ColourSensor,
                      scale: float) -> np.ndarray:
    """(H, W, 3) unit-variance noise as a colour sensor leaves it: one independent value
    per photosite of an RGGB Bayer mosaic, demosaiced bilinearly (a pixel shares its
    neighbours' samples: with the sharpening, the real noise's correlation of 0.37 at
    1 px), then correlated across channels (`channel_corr`). The mosaic's pitch is the
    image's pixel, or k pixels for an image k times the camera's width (k = `scale`
    rounded; the mosaic drawn at 1 / k and enlarged), as the other sizes scale."""
    k = max(1, int(round(scale)))
    ch, cw = -(-h // k), -(-w // k)
    n = _demosaic(rng.standard_normal((ch, cw), np.float32))
    n /= np.maximum(n.reshape(-1, 3).std(0), np.float32(1e-9))  # unit variance, then mixed
    rg, rb, gb = p.channel_corr
    C = np.array([[1, rg, rb], [rg, 1, gb], [rb, gb, 1]], np.float64)
    n = np.asarray(cv2.transform(n, np.linalg.cholesky(C).astype(np.float32)), np.float32)
    if k > 1:
        n = np.asarray(cv2.resize(n, (cw * k, ch * k), interpolation=cv2.INTER_LINEAR),
                       np.float32)[:h, :w]
        n /= np.maximum(n.reshape(-1, 3).std(0), 1e-9)
    return n


def encode(x: np.ndarray) -> np.ndarray:
    """Linear light (0..1, clipped) to the camera's display values (0..1): the BT.709
    transfer function of video cameras, a power 0.45 with a straight toe of slope 4.5 below
    0.018. The toe is what keeps the noise of the darkest pixels small: a pure power has
    an unbounded slope at black, and turned the read noise of a dark desk into 19 grey
    levels of noise at luma 8-32 where the real camera has 6.7 (bench/rgb_realism.py)."""
    x = np.clip(x, 0.0, 1.0)
    return np.where(x < 0.018, 4.5 * x, 1.099 * np.power(np.maximum(x, 0.018), 0.45) - 0.099
                    ).astype(np.float32)


def _auto_exposure(x: np.ndarray, target: float, clip_share: float = 1.0) -> float:
    """The exposure gain that brings the image's mean luma (8-bit BT.601 of the encoded
    image, white clipped) to `target`, or less where more than `clip_share` of the pixels
    would then clip (a channel at white): a camera's average-based exposure control with
    highlight protection, settled."""
    h, w = x.shape[:2]
    if round(h * 0.125) >= 1 and round(w * 0.125) >= 1:
        small = cv2.resize(x, None, fx=0.125, fy=0.125, interpolation=cv2.INTER_AREA)
    else:  # an image under 5 px on a side (1/8 of it rounds to 0): metered as it is
        small = x

    def luma(g: float) -> float:
        return float((encode(small * g) @ YCC[0]).mean() * 255)

    lo, hi = 1e-3, 1e3
    if luma(hi) <= target:  # a black image: no gain reaches the target
        return 1.0
    for _ in range(30):  # the mean luma rises with the gain: bisect in log gain
        mid = float(np.sqrt(lo * hi))
        lo, hi = (mid, hi) if luma(mid) < target else (lo, mid)
    g = float(np.sqrt(lo * hi))
    if clip_share < 1.0:  # the gain at which that share of the pixels reaches white
        top = float(np.quantile(small.max(-1), 1.0 - clip_share))
        if top > 0:
            g = min(g, 1.0 / top)
    return g


def _to_yuv422(d: np.ndarray) -> np.ndarray:
    """8-bit RGB through an 8-bit YUV 4:2:2 stream (each pair of columns shares chroma)."""
    ycc = np.asarray(cv2.transform(d, YCC), np.float32)
    ycc[..., 1:] += 128.0
    w = ycc.shape[1] // 2 * 2
    pair = (ycc[:, 0:w:2, 1:] + ycc[:, 1:w:2, 1:]) / 2
    ycc[:, 0:w:2, 1:] = pair
    ycc[:, 1:w:2, 1:] = pair
    ycc = np.clip(np.round(ycc), 0, 255, out=ycc)
    ycc[..., 1:] -= 128.0
    rgb = np.asarray(cv2.transform(ycc, YCC_INV), np.float32)
    return np.clip(np.round(rgb), 0, 255, out=rgb).astype(np.uint8)


@dataclass(frozen=True)
class SensorState:
    """What a camera keeps for a whole scene (one room, one light): the exposure the
    room's light calls for, relative to the longest exposure at base gain (the drawer's
    light levels are relative: the exposure control normalises them, so the room's
    absolute brightness is drawn here), and the white balance's error."""

    room_exposure: float = 1.0
    awb_error: tuple[float, float] = (1.0, 1.0)  # R and B over G of the light's estimate


def draw_state(rng: np.random.Generator, p: ColourSensor = XTION) -> SensorState:
    """The scene's camera state: the exposure log-uniform over the real clips' range, the
    white balance error log-normal."""
    exposure = float(np.exp(rng.uniform(0.0, np.log(p.room_exposure_max))))
    err = np.exp(rng.standard_normal(2) * np.asarray(p.awb_error))
    return SensorState(exposure, (float(err[0]), float(err[1])))


@functools.lru_cache(maxsize=8)
def _vignette(h: int, w: int, fx: float, fy: float, cx: float, cy: float,
              power: float) -> np.ndarray:
    """(H, W, 1) cos^power of each pixel's angle off the optical axis (the same for every
    view of a camera: made once)."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    f64 = np.float64  # the intrinsics in double precision, as the factor has always been
    tan2 = ((u - f64(cx)) / f64(fx)) ** 2 + ((v - f64(cy)) / f64(fy)) ** 2
    out = ((1.0 / (1.0 + tan2)) ** (power / 2))[..., None]
    out.flags.writeable = False
    return out


def _optics(x: np.ndarray, K: np.ndarray, p: ColourSensor, scale: float) -> np.ndarray:
    """The lens: blur and natural vignetting (cos^power of the angle off the axis)."""
    h, w = x.shape[:2]
    if p.blur_px > 0:
        x = cv2.GaussianBlur(x, (0, 0), p.blur_px * scale, borderType=cv2.BORDER_REFLECT)
    return x * _vignette(h, w, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]),
                         float(K[1, 2]), float(p.vignetting_power))


def xtion(rgb: np.ndarray, rng: np.random.Generator, K: np.ndarray,
          illuminant: np.ndarray | None = None, state: SensorState | None = None,
          p: ColourSensor = XTION) -> tuple[np.ndarray, dict]:
    """The image the camera would give of the drawn scene `rgb` (8-bit, display values of
    linear light ^ (1 / 2.2)), and what it set. `illuminant`: the light's linear RGB (white
    balance removes it); `state`: the scene's camera state (`draw_state`)."""
    h, w = rgb.shape[:2]
    scale = w / 640.0
    state = state or SensorState()
    x = _optics(TO_LINEAR[rgb], K, p, scale)
    light = np.ones(3) if illuminant is None else np.asarray(illuminant, np.float64)
    estimate = light * np.array([state.awb_error[0], 1.0, state.awb_error[1]])
    wb = (np.asarray(p.cast) / (estimate / estimate[1])).astype(np.float32)
    x = x * wb
    # a room too dim for the longest exposure at the highest gain: the image stays darker
    g = _auto_exposure(x, p.ae_target, p.ae_clip_share) * min(
        1.0, p.ae_max_gain / state.room_exposure)
    analog = float(np.clip(state.room_exposure, 1.0, p.ae_max_gain))
    x = x * np.float32(g)
    if p.saturation != 1.0:  # the colour correction, about each pixel's luminance
        y = cv2.transform(x, LUMA_LIN[None])[..., None]
        x = y + np.float32(p.saturation) * (x - y)
    var = np.clip(x, 0, 1) + np.float32(p.noise_floor)
    var *= np.float32(analog) * np.asarray(p.channel_gain, np.float32)
    x += _demosaiced_noise(rng, h, w, p, scale) * (np.float32(p.noise_k) * np.sqrt(var))
    d = encode(x) * np.float32(255.0)
    if p.sharpen_amount > 0:
        soft = cv2.GaussianBlur(d, (0, 0), p.sharpen_px * scale, borderType=cv2.BORDER_REFLECT)
        d = d + p.sharpen_amount * (d - soft)
    out = _to_yuv422(np.clip(d, 0, 255))
    info = {"model": "xtion", "exposure_gain": round(g, 4), "analog_gain": round(analog, 3),
            "white_balance": [round(float(c), 4) for c in wb]}
    return out, info


def apply(rgb: np.ndarray, model: str, rng: np.random.Generator, K: np.ndarray,
          illuminant: np.ndarray | None = None, state: SensorState | None = None
          ) -> tuple[np.ndarray, dict | None]:
    """`rgb` (8-bit) as camera `model` would capture it, and what it set (None: as drawn,
    the same array)."""
    if model == "none":
        return rgb, None
    if model == "xtion":
        return xtion(rgb, rng, K, illuminant, state)
    raise ValueError(f"unknown colour sensor model {model!r} (choose from {MODELS})")
