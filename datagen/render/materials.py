"""Surface materials of the shaded colour image, and the procedural images they sample.

A material is a base colour (linear light) with a roughness and a specular level; its
colour may vary over the surface by an image, looked up either by the mesh's own texture
coordinates (`mapping="uv"`: a scanned mesh's `map_Kd`) or by metric coordinates in the
surface's own frame (`mapping="box"`: the two local axes across the dominant axis of the
normal, `px_per_m` image pixels per metre, mirrored beyond the image so there is no seam).
A box-mapped lookup is filtered to the pixel's footprint on the surface (`albedo`'s
`footprint`): where a pixel covers more than two image pixels it reads a mip level (the
image halved in linear light, blended between levels), and the `grain` shrinks as the
cells it averages grow in number, as a camera's pixel integrates them. Without it a carpet
or a speckled desk 1.5 m away is point-sampled to salt-and-pepper noise and moire.
Procedural images are drawn at metric scale and large enough to cover a surface without
repeating (a 1 m table at 1 mm per pixel), so wood has planks and grain, not swirls, and
tiles have real tile sizes.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import cv2
import numpy as np

GAMMA = 2.2
_ROW = 4096
_TO_LINEAR = ((np.arange(256) / 255.0) ** GAMMA).astype(np.float32)


def to_linear(srgb: np.ndarray) -> np.ndarray:
    """8-bit or 0..1 display values -> linear light (float32)."""
    a = np.asarray(srgb)
    x = a.astype(np.float32) / 255.0 if a.dtype == np.uint8 else a.astype(np.float32)
    return np.power(np.clip(x, 0.0, 1.0), GAMMA)


@dataclass(frozen=True, eq=False)
class Material:
    """Base colour (linear RGB 0..1), optionally modulated by `image` (H, W, 3) uint8
    display values (kept 8-bit: a scanned texture is 2048 x 2048; linearized after
    lookup); `roughness` 0 (mirror-like highlight) .. 1 (matte); `specular` the strength
    of the highlight (0.04 plastic, 0.5 polished metal)."""

    color: tuple[float, float, float] = (0.6, 0.6, 0.6)
    roughness: float = 0.6
    specular: float = 0.04
    image: np.ndarray | None = None
    mapping: Literal["uv", "box"] = "box"
    px_per_m: float = 1000.0
    name: str = "solid"
    #: micro-texture: the albedo times 1 + grain * u, u uniform in [-1, 1] per square cell
    #: of `grain_m` metres of the box-mapped surface (0: none; not drawn by Cycles or pybullet)
    grain: float = 0.0
    grain_m: float = 0.0005
    #: the image's mip levels 1, 2, ... (linear light, float32), made on first need
    _mips: list = field(default_factory=list, init=False, repr=False, compare=False)

    def albedo(self, local: np.ndarray, normal_local: np.ndarray,
               uv: np.ndarray | None, footprint: np.ndarray | None = None) -> np.ndarray:
        """(N, 3) linear albedo at points `local` (N, 3; metres in the surface's frame) with
        normals `normal_local` (N, 3), or texture coordinates `uv` (N, 2) for "uv".
        `footprint` (N,): the width (metres) of the surface a pixel covers there; a box
        mapping is then filtered to it (none: point samples)."""
        base = np.asarray(self.color, np.float32)
        box = self.mapping == "box" or uv is None
        if box and (self.image is not None or self.grain > 0):
            dom = np.argmax(np.abs(normal_local), axis=1)
            a = np.where(dom == 0, local[:, 1], local[:, 0])
            b = np.where(dom == 2, local[:, 1], local[:, 2])
        if self.image is None:
            out = np.broadcast_to(base, (len(local), 3))
            return out * self._grain(a, b, footprint)[:, None] if self.grain > 0 else out
        h, w = self.image.shape[:2]
        if not box:
            assert uv is not None  # box mapping is used where there are no UVs
            x = uv[:, 0] * w - 0.5
            y = (1.0 - uv[:, 1]) * h - 0.5  # OBJ v runs up the image
            wrap = cv2.BORDER_WRAP  # UV atlases are made to repeat
        else:
            x = a * self.px_per_m + w / 2
            y = b * self.px_per_m + h / 2
            wrap = cv2.BORDER_REFLECT_101
        lin = _TO_LINEAR[_lookup(self.image, x, y, wrap)]
        if box and footprint is not None:  # minified: mip levels, blended (trilinear)
            # the level whose blur is the footprint's: a pixel's box of W image pixels has
            # sigma 0.29 W, level L of the pyramid (pyrDown's 5-tap kernel, sigma 1 at each
            # level) sqrt((4^L - 1) / 3), about 0.29 x 2^(L + 1) from L = 2 on: L = log2 W - 1
            level = np.log2(np.maximum(np.asarray(footprint, np.float32) * self.px_per_m,
                                       1.0)) - np.float32(1.0)
            far = np.flatnonzero(level > 0)
            if far.size:
                lin[far] = self._minified(x[far], y[far], level[far], lin[far], wrap)
        out = lin * base
        return out * self._grain(a, b, footprint)[:, None] if box and self.grain > 0 else out

    def _minified(self, x: np.ndarray, y: np.ndarray, level: np.ndarray,
                  level0: np.ndarray, wrap: int) -> np.ndarray:
        """Linear colour at image points (x, y) read at fractional mip `level` (> 0): the
        two levels around it blended (`level0`: the samples of level 0)."""
        assert self.image is not None
        if not self._mips:  # halve in linear light while a side is over 4 pixels
            img, levels = _TO_LINEAR[self.image], list[np.ndarray]()
            while min(img.shape[:2]) > 4 and len(levels) < 12:
                img = np.asarray(cv2.pyrDown(img, borderType=cv2.BORDER_REFLECT_101),
                                 np.float32)
                levels.append(img)
            self._mips[:] = levels  # whole, at once
        level = np.minimum(level, len(self._mips))
        lo = np.floor(level).astype(np.int64)
        frac = (level - lo).astype(np.float32)[:, None]
        out = np.empty_like(level0)

        def at(k: int, idx: np.ndarray) -> np.ndarray:
            if k == 0:
                return level0[idx]
            s = np.float32(2.0 ** -k)  # pyrDown's pixel i sits on pixel 2i of the level above
            return _lookup(self._mips[k - 1], x[idx] * s, y[idx] * s, wrap)

        for k in np.unique(lo):
            idx = np.flatnonzero(lo == k)
            a = at(int(k), idx)
            if k < len(self._mips):
                a = a + frac[idx] * (at(int(k) + 1, idx) - a)
            out[idx] = a
        return out

    def _grain(self, a: np.ndarray, b: np.ndarray,
               footprint: np.ndarray | None = None) -> np.ndarray:
        """(N,) 1 + grain * u, u in [-1, 1] hashed from the cell of (a, b) (metres); where
        a pixel covers several cells (`footprint`, metres) its amplitude falls as their
        mean's: by the cells' count across, grain_m / footprint."""
        ia = np.floor(a / self.grain_m).astype(np.int64).astype(np.uint64)
        ib = np.floor(b / self.grain_m).astype(np.int64).astype(np.uint64)
        hsh = ia * np.uint64(0x9E3779B1) + ib * np.uint64(0x85EBCA77)
        hsh ^= hsh >> np.uint64(15)
        hsh *= np.uint64(0x2C1B3C6D)
        hsh ^= hsh >> np.uint64(12)
        u = (hsh & np.uint64(0xFFFF)).astype(np.float32) * np.float32(2 / 65535) - 1
        if footprint is not None:
            u *= np.minimum(1.0, np.float32(self.grain_m) / np.maximum(
                np.asarray(footprint, np.float32), np.float32(1e-9)))
        return 1 + np.float32(self.grain) * u


def _lookup(img: np.ndarray, x: np.ndarray, y: np.ndarray, wrap: int) -> np.ndarray:
    """Bilinear samples of `img` (uint8 or float32) at image points (x, y): (N, 3)."""
    n = len(x)
    rows = -(-n // _ROW)  # remap takes maps under 32767 rows: lay the points out in rows
    mx = np.zeros(rows * _ROW, np.float32)
    my = np.zeros(rows * _ROW, np.float32)
    mx[:n], my[:n] = x, y
    tex = cv2.remap(img, mx.reshape(rows, _ROW), my.reshape(rows, _ROW), cv2.INTER_LINEAR,
                    borderMode=wrap)
    return np.asarray(tex).reshape(-1, 3)[:n]


def solid(rgb: tuple[float, float, float] | np.ndarray, roughness: float = 0.6,
          specular: float = 0.04, name: str = "solid") -> Material:
    """A plain material from a display colour (sRGB 0..1)."""
    lin = to_linear(np.asarray(rgb, np.float32))
    return Material((float(lin[0]), float(lin[1]), float(lin[2])), roughness, specular,
                    name=name)


def textured(image_rgb_u8: np.ndarray, roughness: float = 0.6, specular: float = 0.04,
             mapping: Literal["uv", "box"] = "uv", px_per_m: float = 1000.0,
             name: str = "texture") -> Material:
    """A material whose colour is an image (8-bit RGB, display values)."""
    img = np.ascontiguousarray(image_rgb_u8[..., :3], dtype=np.uint8)
    return Material((1.0, 1.0, 1.0), roughness, specular, img, mapping, px_per_m, name)


# -- procedural images (RGB uint8, display values) ------------------------------------------
def noise2(rng: np.random.Generator, h: int, w: int, cell: float) -> np.ndarray:
    """Smooth value noise in [0, 1] with features about `cell` pixels across."""
    gh, gw = max(2, int(h / cell) + 2), max(2, int(w / cell) + 2)
    g = rng.random((gh, gw)).astype(np.float32)
    return cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC).clip(0, 1)


def _u8(img: np.ndarray) -> np.ndarray:
    return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)


def wood_planks(rng: np.random.Generator, h: int, w: int, px_per_m: float,
                tone: np.ndarray | None = None) -> np.ndarray:
    """Planks along x (8-20 cm wide, 0.6-1.6 m long, staggered joints), each with its own
    tone and straight, slightly wavy grain lines; thin dark joints."""
    tone = np.array([0.55, 0.36, 0.20]) if tone is None else tone
    img = np.zeros((h, w, 3), np.float32)
    pw = int(rng.uniform(0.08, 0.2) * px_per_m)
    length = int(rng.uniform(0.6, 1.6) * px_per_m)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    warp = noise2(rng, h, w, 0.12 * px_per_m) * 6.0
    fine = noise2(rng, h, w, 0.004 * px_per_m)
    for y0 in range(0, h, pw):
        rows = slice(y0, min(h, y0 + pw))
        offset = int(rng.integers(0, length))
        for x0 in range(-offset, w, length):
            cols = slice(max(0, x0), min(w, x0 + length))
            shade = rng.uniform(0.8, 1.15)
            period = rng.uniform(0.004, 0.009) * px_per_m  # grain lines 4-9 mm apart
            phase = rng.uniform(0, 2 * np.pi)
            g = np.sin((yy[rows, cols] + warp[rows, cols]) * 2 * np.pi / period + phase)
            grain = 0.9 + 0.04 * g + 0.1 * fine[rows, cols]
            img[rows, cols] = tone * shade * grain[..., None]
            img[rows, max(0, x0):max(0, x0) + 2] *= 0.55  # butt joint
        img[y0:y0 + 2] *= 0.55  # long joint
    return _u8(img)


def tiles(rng: np.random.Generator, h: int, w: int, px_per_m: float,
          tone: np.ndarray | None = None) -> np.ndarray:
    """Square tiles 15-40 cm with 3-6 mm grout, each tile's tone slightly different."""
    tone = np.array([0.82, 0.80, 0.75]) if tone is None else tone
    step = max(4, int(rng.uniform(0.15, 0.4) * px_per_m))
    grout = max(1, int(rng.uniform(0.003, 0.006) * px_per_m))
    ny, nx = h // step + 1, w // step + 1
    shade = rng.uniform(0.9, 1.05, (ny, nx)).astype(np.float32)
    cells = np.kron(shade, np.ones((step, step), np.float32))[:h, :w]
    img = cells[..., None] * tone * (0.95 + 0.05 * noise2(rng, h, w, 0.02 * px_per_m))[..., None]
    line = (np.arange(max(h, w)) % step) < grout
    img[line[:h], :] = tone * 0.45
    img[:, line[:w]] = tone * 0.45
    return _u8(img)


def fabric(rng: np.random.Generator, h: int, w: int, px_per_m: float,
           tone: np.ndarray | None = None) -> np.ndarray:
    """Woven cloth: a 1-2 mm weave of two thread tones over a soft mottling."""
    tone = rng.uniform(0.15, 0.8, 3) if tone is None else tone
    period = max(2.0, rng.uniform(0.001, 0.002) * px_per_m)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    weave = 0.5 + 0.5 * np.sin(xx * 2 * np.pi / period) * np.sin(yy * 2 * np.pi / period)
    mottle = noise2(rng, h, w, 0.05 * px_per_m)
    v = 0.8 + 0.15 * weave + 0.1 * mottle
    return _u8(tone * v[..., None])


def brushed_metal(rng: np.random.Generator, h: int, w: int, px_per_m: float,
                  tone: np.ndarray | None = None) -> np.ndarray:
    """Brushed steel or aluminium: fine streaks along x."""
    tone = np.array([0.62, 0.63, 0.65]) * rng.uniform(0.85, 1.1) if tone is None else tone
    streak = cv2.resize(rng.random((h, max(2, w // 64))).astype(np.float32), (w, h),
                        interpolation=cv2.INTER_LINEAR)
    v = 0.88 + 0.12 * streak + 0.05 * noise2(rng, h, w, 0.05 * px_per_m)
    return _u8(tone * v[..., None])


def painted(rng: np.random.Generator, h: int, w: int, px_per_m: float,
            tone: np.ndarray | None = None) -> np.ndarray:
    """Painted plaster: a flat colour with soft blotches and a fine roughness."""
    tone = np.array([0.80, 0.79, 0.74]) if tone is None else tone
    v = 0.92 + 0.06 * noise2(rng, h, w, 0.3 * px_per_m) + 0.03 * noise2(rng, h, w, 3)
    return _u8(tone * v[..., None])


#: display colours of plain boards and desks (melamine, plastic laminate, lacquer): white,
#: light and mid grey, beige, and the dark brown and black of office desks
PLAIN_TONES = ((0.86, 0.86, 0.84), (0.78, 0.78, 0.76), (0.55, 0.55, 0.54), (0.80, 0.74, 0.62),
               (0.22, 0.17, 0.13), (0.10, 0.10, 0.10))


def melamine(rng: np.random.Generator, h: int, w: int, px_per_m: float,
             tone: np.ndarray | None = None) -> np.ndarray:
    """A plain board or desk top (melamine, plastic laminate, lacquer): one flat colour with
    a faint, broad mottle and no grain. The tables of YCB-Video's clips are such boards (a
    white board, a plain dark desk); on them the flattest image blocks show the camera's
    noise and nothing else."""
    tone = np.array(PLAIN_TONES[int(rng.integers(len(PLAIN_TONES)))]) * rng.uniform(
        0.9, 1.05) if tone is None else tone
    v = 0.975 + 0.025 * noise2(rng, h, w, 0.25 * px_per_m)
    return _u8(tone * v[..., None])


def random_pattern(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """A domain-randomization image made for one scene: colour grid, stripes, checkers,
    coloured noise, or a blend of two of them (Tobin et al. 2017)."""
    def one() -> np.ndarray:
        kind = int(rng.integers(4))
        c = rng.random((6, 3)).astype(np.float32)
        if kind == 0:
            n = int(rng.integers(3, 12))
            idx = rng.integers(0, 6, (n, n))
            return cv2.resize(c[idx], (w, h), interpolation=cv2.INTER_NEAREST)
        if kind == 1:
            period = int(rng.integers(4, 64))
            band = ((np.arange(max(h, w)) // period) % 2).astype(bool)
            img = np.where(band[:h, None, None], c[0], c[1]) * np.ones((h, w, 1), np.float32)
            return img if rng.random() < 0.5 else np.ascontiguousarray(
                cv2.resize(img.transpose(1, 0, 2), (w, h)))
        if kind == 2:
            period = int(rng.integers(4, 80))
            y, x = np.mgrid[0:h, 0:w] // period
            return np.where(((x + y) % 2 == 0)[..., None], c[0], c[1]).astype(np.float32)
        return np.stack([noise2(rng, h, w, float(rng.integers(3, 48))) for _ in range(3)], -1)
    img = one()
    if rng.random() < 0.3:
        t = float(rng.uniform(0.3, 0.7))
        img = t * img + (1 - t) * one()
    return _u8(img)


PR_SURFACES = {"wood": (wood_planks, 0.55, 0.06), "laminate": (wood_planks, 0.35, 0.12),
               "tiles": (tiles, 0.3, 0.15), "fabric": (fabric, 0.9, 0.01),
               "metal": (brushed_metal, 0.25, 0.5), "painted": (painted, 0.85, 0.02),
               "melamine": (melamine, 0.4, 0.08)}


#: the micro-texture of surface kinds (Material.grain): real wood, paint and cloth vary
#: at the sub-millimetre scale a close camera resolves, finer than their images' pixels
GRAIN = {"wood": 0.15, "laminate": 0.15, "tiles": 0.1, "fabric": 0.15, "metal": 0.08,
         "painted": 0.15, "melamine": 0.02}


def surface(kind: str, rng: np.random.Generator, size_m: tuple[float, float],
            px_per_m: float, tone: np.ndarray | None = None,
            kinds: dict | None = None) -> Material:
    """A PR surface material (`kinds`, default `PR_SURFACES`: kind -> (maker, roughness,
    specular)) covering `size_m` metres without repeating."""
    make, rough, spec = (PR_SURFACES if kinds is None else kinds)[kind]
    if kind == "laminate" and tone is None:
        tone = np.array([0.78, 0.66, 0.50]) * rng.uniform(0.85, 1.1)
    h = min(2048, max(16, int(size_m[1] * px_per_m)))
    w = min(2048, max(16, int(size_m[0] * px_per_m)))
    scale = min(h / (size_m[1] * px_per_m), w / (size_m[0] * px_per_m))
    img = make(rng, h, w, px_per_m * scale, tone)
    m = textured(img, rough, spec, "box", px_per_m * scale, kind)
    return replace(m, grain=GRAIN.get(kind, 0.0))
