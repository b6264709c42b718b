"""Procedural surface detail of PR backgrounds: what real tabletop captures show around the
objects, drawn at metric scale (RGB uint8 display values, `px_per_m` image pixels per metre,
for `mapping="box"`: the image centred on the surface's local origin, datagen.render.materials).

- a keyboard: rows of keys 19 mm apart with a legend on each, a space bar, a dark or light body;
- book and magazine covers, cartons: a colour field, a picture (procedural, or a crop of a
  `--textures` photo), a title in large letters and lines of small text, a barcode;
- paper: printed pages (justified lines of words) or a notebook (ruled lines, a margin,
  handwriting-like strokes), and sheets of it lying on a table;
- a phone (screen with an icon grid, or dark glass), a remote (rows of buttons);
- a monitor's screen: a desktop with icons, a taskbar and windows of text, lists or
  pictures, or switched off;
- carpet (loop pile: rows of loops over a dark backing, flecks of other colours) and a speckled
  desk laminate (the grey of office desks).

Letters are OpenCV's Hershey glyphs of random words: at the camera's scale they read as
print, as in a real capture, with the edge density of print.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import ArrayLike

from datagen.render.materials import noise2

_LETTERS = np.array(list("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789"))
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _canvas(size_m: tuple[float, float], px_per_m: float, rgb: ArrayLike) -> np.ndarray:
    w = max(16, int(round(size_m[0] * px_per_m)))
    h = max(16, int(round(size_m[1] * px_per_m)))
    img = np.empty((h, w, 3), np.uint8)
    img[:] = _u8c(rgb)
    return img


def _u8c(rgb: ArrayLike) -> tuple[int, int, int]:
    c = np.clip(np.asarray(rgb, float), 0, 1) * 255 + 0.5
    return int(c[0]), int(c[1]), int(c[2])


def _word(rng: np.random.Generator, lo: int = 2, hi: int = 9) -> str:
    return "".join(_LETTERS[rng.integers(0, 52, int(rng.integers(lo, hi)))])


def text_block(img: np.ndarray, rng: np.random.Generator, x0: int, y0: int, x1: int, y1: int,
               height_px: float, rgb: ArrayLike, thick: int = 1,
               ragged: bool = True) -> None:
    """Lines of random words of cap height `height_px` filling the box (x0, y0)-(x1, y1)."""
    scale = max(height_px, 1.0) / 22.0  # SIMPLEX: ~22 px cap height at scale 1
    pitch = max(2, int(round(height_px * 1.7)))
    col = _u8c(rgb)
    y = y0 + int(round(height_px))
    while y <= y1:
        x = x0
        end = x1
        if ragged and rng.random() >= 0.8:  # a paragraph's last line
            end = int(x0 + (x1 - x0) * rng.uniform(0.3, 0.9))
        while x < end:
            word = _word(rng)
            (tw, _), _ = cv2.getTextSize(word, _FONT, scale, thick)
            if x + tw > end:
                break
            cv2.putText(img, word, (x, y), _FONT, scale, col, thick, cv2.LINE_AA)
            x += tw + max(2, int(height_px * 0.8))
        y += pitch


def _picture(rng: np.random.Generator, h: int, w: int,
             photos: Sequence[np.ndarray]) -> np.ndarray:
    """A photo crop (of `photos`) or a procedural picture: coloured blobs over a gradient."""
    if photos and rng.random() < 0.6:
        p = photos[int(rng.integers(len(photos)))]
        ph, pw = p.shape[:2]
        s = max(w / pw, h / ph) * rng.uniform(1.0, 1.6)
        big = cv2.resize(p, (max(w, int(pw * s) + 1), max(h, int(ph * s) + 1)),
                         interpolation=cv2.INTER_AREA)
        y = int(rng.integers(0, big.shape[0] - h + 1))
        x = int(rng.integers(0, big.shape[1] - w + 1))
        return np.ascontiguousarray(big[y:y + h, x:x + w, :3])
    c = rng.random((3, 3))
    t = noise2(rng, h, w, max(4.0, min(h, w) / 3))[..., None]
    img = c[0] * t + c[1] * (1 - t)
    for _ in range(int(rng.integers(3, 9))):
        m = noise2(rng, h, w, max(3.0, min(h, w) / rng.uniform(4, 12))) > rng.uniform(0.6, 0.75)
        img[m] = rng.random(3) * (0.6 + 0.4 * noise2(rng, h, w, 6.0)[m][:, None])
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)


def _barcode(img: np.ndarray, rng: np.random.Generator, x0: int, y0: int, w: int, h: int
             ) -> None:
    cv2.rectangle(img, (x0, y0), (x0 + w, y0 + h), (250, 250, 250), -1)
    x = x0 + 2
    while x < x0 + w - 3:
        bw = int(rng.integers(1, 4))
        cv2.rectangle(img, (x, y0 + 2), (x + bw - 1, y0 + h - 2), (20, 20, 20), -1)
        x += bw + int(rng.integers(1, 4))


def cover(rng: np.random.Generator, size_m: tuple[float, float], px_per_m: float,
          kind: str = "book", photos: Sequence[np.ndarray] = ()) -> np.ndarray:
    """A book, magazine or carton face: colour field, picture, title and small print."""
    base = rng.uniform(0.1, 0.95, 3) * (rng.uniform(0.3, 1.0) if kind == "book" else 1.0)
    img = _canvas(size_m, px_per_m, base)
    h, w = img.shape[:2]
    ink = (0.05, 0.05, 0.05) if base.mean() > 0.5 else (0.95, 0.95, 0.92)
    mm = px_per_m / 1000.0
    if kind == "magazine":  # a picture over the whole cover, the masthead on it
        img[:] = _picture(rng, h, w, photos)
        text_block(img, rng, int(6 * mm), int(6 * mm), w - int(6 * mm), int(30 * mm),
                   18 * mm, rng.random(3), max(1, int(3 * mm)), ragged=False)
        text_block(img, rng, int(8 * mm), int(h * 0.6), int(w * 0.55), h - int(8 * mm),
                   3 * mm, ink, 1)
    else:
        ph = int(h * rng.uniform(0.3, 0.55))
        py = int(rng.uniform(0.25, 0.45) * h)
        px0 = int(w * rng.uniform(0.05, 0.2))
        img[py:py + ph, px0:w - px0] = _picture(rng, ph, w - 2 * px0, photos)
        text_block(img, rng, int(8 * mm), int(8 * mm), w - int(8 * mm), py - int(4 * mm),
                   min(14 * mm, py / 3), ink, max(1, int(2 * mm)), ragged=False)
        text_block(img, rng, int(8 * mm), py + ph + int(4 * mm), w - int(8 * mm),
                   h - int(6 * mm), 3 * mm, ink, 1)
        if kind == "carton":
            bw, bh = int(30 * mm), int(15 * mm)
            if w > bw + 4 and h > bh + 4:
                _barcode(img, rng, w - bw - int(4 * mm), h - bh - int(4 * mm), bw, bh)
    return img


def paper(rng: np.random.Generator, size_m: tuple[float, float], px_per_m: float,
          notebook: bool = False, print_mm: float = 2.2) -> np.ndarray:
    """A printed page (justified lines of words of cap height `print_mm`, a heading), or a
    notebook page (blue ruled lines 7 mm apart, a red margin, handwriting-like strokes on
    some lines)."""
    tone = np.array([0.95, 0.94, 0.90]) * rng.uniform(0.92, 1.0)
    img = _canvas(size_m, px_per_m, tone)
    h, w = img.shape[:2]
    mm = px_per_m / 1000.0
    if not notebook:
        text_block(img, rng, int(20 * mm), int(18 * mm), w - int(20 * mm), int(30 * mm),
                   5 * mm, (0.1, 0.1, 0.1), max(1, int(mm)), ragged=False)
        text_block(img, rng, int(20 * mm), int(34 * mm), w - int(20 * mm), h - int(20 * mm),
                   print_mm * mm, (0.15, 0.15, 0.15), 1)
        return img
    step = max(3, int(7 * mm))
    for y in range(int(25 * mm), h, step):
        cv2.line(img, (0, y), (w - 1, y), (150, 170, 215), 1)
    cv2.line(img, (int(25 * mm), 0), (int(25 * mm), h - 1), (220, 120, 120), 1)
    pen = (40, 50, 120) if rng.random() < 0.6 else (40, 40, 40)
    for y in range(int(25 * mm) + step, h, step):
        if rng.random() < 0.4:
            continue
        x = int(28 * mm)
        end = int(w * rng.uniform(0.4, 0.95))
        pts = []
        while x < end:  # a wavy stroke: letters joined up
            pts.append((x, y - int(rng.uniform(0.5, 4.5) * mm)))
            x += max(1, int(rng.uniform(0.8, 2.0) * mm))
        if len(pts) > 1:
            cv2.polylines(img, [np.array(pts, np.int32)], False, pen, 1, cv2.LINE_AA)
    return img


def keyboard(rng: np.random.Generator, size_m: tuple[float, float], px_per_m: float
             ) -> np.ndarray:
    """Keys on a 19 mm pitch (5-6 rows as the depth allows, a space bar in the front row),
    each with a one- or two-letter legend; dark keys on a dark body, or light on light."""
    dark = rng.random() < 0.7
    body = np.array([0.08, 0.08, 0.09]) if dark else np.array([0.78, 0.78, 0.76])
    img = _canvas(size_m, px_per_m, body * rng.uniform(0.8, 1.1))
    h, w = img.shape[:2]
    mm = px_per_m / 1000.0
    key = body * (1.6 if dark else 1.1) + (0.05 if dark else 0.0)
    legend = (0.85, 0.85, 0.85) if dark else (0.15, 0.15, 0.15)
    pitch, gap = 19 * mm, 3 * mm
    rows = max(1, min(6, int((h - 8 * mm) // pitch)))
    y0 = (h - rows * pitch) / 2
    for r in range(rows):
        x = 6 * mm + (0, 0, 0.5, 0.75, 1.25, 0)[r % 6] * pitch
        while x + pitch < w - 6 * mm:
            kw = pitch
            if r == rows - 1 and abs(x + pitch / 2 - w * 0.45) < 3 * pitch:
                kw = 6 * pitch  # the space bar
            x1 = min(x + kw - gap, w - 6 * mm)
            ya, yb = int(y0 + r * pitch), int(y0 + (r + 1) * pitch - gap)
            shade = np.clip(key * rng.uniform(0.95, 1.05), 0, 1)
            cv2.rectangle(img, (int(x), ya), (int(x1), yb), _u8c(shade), -1)
            cv2.rectangle(img, (int(x), yb - max(1, int(2 * mm))), (int(x1), yb),
                          _u8c(shade * 0.75), -1)  # the key's front face, in shade
            if kw == pitch:
                txt = _word(rng, 1, 3 if rng.random() < 0.15 else 2).upper()
                cv2.putText(img, txt, (int(x + 3 * mm), int(ya + 8 * mm)), _FONT,
                            4.5 * mm / 22, _u8c(legend), 1, cv2.LINE_AA)
            x += kw
    return img


def phone(rng: np.random.Generator, size_m: tuple[float, float], px_per_m: float
          ) -> np.ndarray:
    """A phone face up: a bezel round a dark screen, half the time lit with an icon grid."""
    img = _canvas(size_m, px_per_m, np.full(3, rng.uniform(0.03, 0.25)))
    h, w = img.shape[:2]
    mm = px_per_m / 1000.0
    b = int(4 * mm)
    cv2.rectangle(img, (b, b), (w - b, h - b), (12, 12, 14), -1)
    if rng.random() < 0.5:
        step = int(13 * mm)
        for y in range(b + int(4 * mm), h - b - step, step):  # the phone lies along x
            for x in range(b + int(14 * mm), w - b - step, step):
                cv2.rectangle(img, (x, y), (x + int(9 * mm), y + int(9 * mm)),
                              _u8c(rng.uniform(0.2, 1.0, 3)), -1)
    return img


def remote(rng: np.random.Generator, size_m: tuple[float, float], px_per_m: float
           ) -> np.ndarray:
    """A remote control: two rows of round buttons along it, a red one. The rows keep off
    the image's middle band, which box mapping lays on the remote's sides."""
    body = np.full(3, rng.uniform(0.05, 0.3))
    img = _canvas(size_m, px_per_m, body)
    h, w = img.shape[:2]
    mm = px_per_m / 1000.0
    for x in range(int(12 * mm), w - int(8 * mm), int(11 * mm)):
        for y in (h * 0.2, h * 0.8):
            c = (200, 40, 40) if x < int(20 * mm) and y < h * 0.4 else _u8c(body * 2.2 + 0.1)
            cv2.circle(img, (x, int(y)), max(1, int(3 * mm)), c, -1, cv2.LINE_AA)
    return img


#: loop-pile carpet: the loops' pitch across and along their rows (m; each carpet's
#: scaled by CARPET_SCALE), the backing's brightness between loops (share of the yarn's)
#: and the spread of the loops' tones. The office carpets of YCB-Video (clips 0000 and
#: 0001) show rows of loops with dark gaps, their grey-level std over mean 0.55 and 0.64
#: (40 px windows of 000001, 0.9 m away), ours 0.23 with the earlier per-tuft speckle and
#: 0.53 with these (a carpet plane 0.9 m away at 38 degrees, the Xtion's intrinsics, drawn
#: and passed through `--rgb-sensor xtion`, 4 seeds). The two carpets' pitches differ: about
#: 3 px at 1.3 m in 0000 and 5 px at 1.5 m in 0001 (4 and 7 mm).
CARPET_PITCH = (0.004, 0.003)
CARPET_SCALE = (1.0, 1.9)
CARPET_GAP = 0.12
CARPET_SPREAD = 0.4


def carpet(rng: np.random.Generator, h: int, w: int, px_per_m: float,
           tone: np.ndarray | None = None) -> np.ndarray:
    """Loop-pile carpet: rows of yarn loops (CARPET_PITCH x CARPET_SCALE), each row offset
    by half a loop, every loop a bump of its own tone (CARPET_SPREAD) over a dark backing
    (CARPET_GAP), a share of loops of a second and third yarn colour (flecks, as office
    carpet tiles) and a 5 cm mottle. Drawn per pixel from the loops' grid (a floor's image
    is 2048 x 2048)."""
    tone = np.array([0.42, 0.36, 0.27]) * rng.uniform(0.6, 1.2) if tone is None else tone
    scale = float(rng.uniform(*CARPET_SCALE)) * px_per_m
    pr, pc = CARPET_PITCH[0] * scale, CARPET_PITCH[1] * scale  # loop pitch in px
    rows, cols = int(h / pr) + 2, int(w / pc) + 2
    shade = (1 + CARPET_SPREAD * rng.standard_normal((rows, cols), dtype=np.float32))
    yarn = np.broadcast_to(tone.astype(np.float32), (rows, cols, 3)) * \
        np.clip(shade, 0.2, 2.0)[..., None]
    yarn = np.ascontiguousarray(yarn)
    for share, lo, hi in ((0.15, 0.02, 0.2), (0.08, 0.3, 0.8)):  # dark and light flecks:
        fleck = rng.random((rows, cols), dtype=np.float32) < share  # greys of a tint
        yarn[fleck] = np.float32(rng.uniform(lo, hi)) * rng.uniform(0.75, 1.25, 3).astype(
            np.float32) * rng.uniform(0.7, 1.3, (int(fleck.sum()), 1)).astype(np.float32)
    yy = (np.arange(h, dtype=np.float32) + 0.5) / np.float32(pr)
    r = np.floor(yy).astype(np.int64)
    odd = r % 2 == 1  # odd rows half a loop along
    img = np.empty((h, w, 3), np.float32)
    bump = np.empty((h, w), np.float32)
    for rows, shift in ((~odd, 0.0), (odd, 0.5)):
        u = (np.arange(w, dtype=np.float32) + 0.5) / np.float32(pc) + np.float32(shift)
        c = np.floor(u).astype(np.int64)
        img[rows] = yarn[r[rows]][:, c]
        bump[rows] = np.sin(np.pi * (yy[rows] - r[rows]))[:, None] * np.sin(np.pi * (u - c))
    v = np.float32(CARPET_GAP) + np.float32(1 - CARPET_GAP) * np.sqrt(np.maximum(bump, 0))
    v *= 0.85 + 0.3 * noise2(rng, h, w, 0.05 * px_per_m)  # the mottle
    img *= v[..., None]
    return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)


def speckled(rng: np.random.Generator, h: int, w: int, px_per_m: float,
             tone: np.ndarray | None = None) -> np.ndarray:
    """Speckled desk laminate: a grey with a fine salt-and-pepper of lighter and darker
    grains (0.5-1.5 mm) and a faint mottle."""
    tone = np.full(3, rng.uniform(0.22, 0.6)) * rng.uniform(0.95, 1.05, 3) \
        if tone is None else tone
    cell = max(1.0, 0.0008 * px_per_m)
    g = rng.standard_normal((max(2, int(h / cell) + 1), max(2, int(w / cell) + 1)),
                            dtype=np.float32)
    if g.shape != (h, w):
        g = np.asarray(cv2.resize(g, (w, h), interpolation=cv2.INTER_LINEAR), np.float32)
    v = 255 * (1.0 + 0.3 * g + 0.06 * (noise2(rng, h, w, 0.1 * px_per_m) - 0.5))
    img = v[..., None] * tone.astype(np.float32)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


def lay_sheets(img: np.ndarray, rng: np.random.Generator, px_per_m: float, count: int
               ) -> np.ndarray:
    """`img` (a table's image) with `count` printed A4 sheets lying on it, turned at random."""
    out = img.copy()
    h, w = out.shape[:2]
    for _ in range(count):
        # print no finer than 2 image pixels per line stroke: lines of words, not a haze
        sheet = paper(rng, (0.21, 0.297), px_per_m, notebook=rng.random() < 0.3,
                      print_mm=max(2.2, 2200.0 / px_per_m))
        # box mapping runs a table image's rows along +y: flipped, the print reads the
        # right way round from above
        sheet = np.ascontiguousarray(sheet[::-1])
        sh, sw = sheet.shape[:2]
        ang = float(rng.uniform(-40, 40))
        cx, cy = float(rng.uniform(0.15, 0.85) * w), float(rng.uniform(0.15, 0.85) * h)
        r = int(np.hypot(sh, sw) / 2) + 2  # the sheet's reach: blend only there
        x0, y0 = max(0, int(cx) - r), max(0, int(cy) - r)
        x1, y1 = min(w, int(cx) + r), min(h, int(cy) + r)
        if x1 <= x0 or y1 <= y0:
            continue
        M = cv2.getRotationMatrix2D((sw / 2, sh / 2), ang, 1.0)
        M[:, 2] += (cx - sw / 2 - x0, cy - sh / 2 - y0)
        size = (x1 - x0, y1 - y0)
        warped = cv2.warpAffine(sheet, M, size, flags=cv2.INTER_LINEAR).astype(np.float32)
        a = cv2.warpAffine(np.ones((sh, sw), np.float32), M, size,
                           flags=cv2.INTER_LINEAR)[..., None]
        region = out[y0:y1, x0:x1].astype(np.float32)
        out[y0:y1, x0:x1] = (region * (1 - a) + warped * a + 0.5).astype(np.uint8)
    return out


def screen(rng: np.random.Generator, size_m: tuple[float, float], px_per_m: float
           ) -> np.ndarray:
    """A monitor's screen as a camera sees it (`size_m`: width, height; the image upright):
    a quarter of the time switched off (dark glass with a faint sheen); else a desktop (a
    picture or a gradient, a column of icons, a taskbar with buttons) with one to three
    windows on it, each a title bar over a document (lines of words), a list or a picture."""
    w = max(16, int(round(size_m[0] * px_per_m)))
    h = max(16, int(round(size_m[1] * px_per_m)))
    mm = px_per_m / 1000.0
    if rng.random() < 0.25:
        v = np.linspace(rng.uniform(0.02, 0.05), rng.uniform(0.06, 0.12), w, dtype=np.float32)
        sheen = v[None, :] * (1 + 0.2 * noise2(rng, h, w, 60 * mm))
        return np.repeat((np.clip(sheen, 0, 1) * 255 + 0.5).astype(np.uint8)[..., None], 3, 2)
    a, b = rng.uniform(0.05, 0.7, 3), rng.uniform(0.05, 0.7, 3)
    t = np.linspace(0, 1, h, dtype=np.float32)[:, None, None]
    img = (np.clip(a * (1 - t) + b * t, 0, 1) * np.ones((1, w, 1)) * 255).astype(np.uint8)
    if rng.random() < 0.5:  # a wallpaper: a picture, toned down by the gradient
        img = ((img.astype(np.uint16) + _picture(rng, h, w, ())) // 2).astype(np.uint8)
    img = np.ascontiguousarray(img)
    bar = max(3, int(9 * mm))  # the taskbar along the bottom
    cv2.rectangle(img, (0, h - bar), (w - 1, h - 1), _u8c(np.full(3, rng.uniform(0.1, 0.3))),
                  -1)
    for x in range(int(4 * mm), int(w * rng.uniform(0.2, 0.5)), int(10 * mm)):
        cv2.rectangle(img, (x, h - bar + int(2 * mm)), (x + int(6 * mm), h - int(2 * mm)),
                      _u8c(rng.uniform(0.3, 1.0, 3)), -1)
    for y in range(int(6 * mm), h - bar - int(14 * mm), int(16 * mm)):  # desktop icons
        if rng.random() < 0.7:
            cv2.rectangle(img, (int(5 * mm), y), (int(13 * mm), y + int(8 * mm)),
                          _u8c(rng.uniform(0.2, 1.0, 3)), -1)
            text_block(img, rng, int(3 * mm), y + int(9 * mm), int(16 * mm), y + int(12 * mm),
                       2 * mm, (0.95, 0.95, 0.95), 1, ragged=False)
    for _ in range(int(rng.integers(1, 4))):
        ww, wh = int(w * rng.uniform(0.35, 0.8)), int((h - bar) * rng.uniform(0.4, 0.9))
        x0 = int(rng.integers(int(20 * mm), max(int(20 * mm) + 1, w - ww)))
        y0 = int(rng.integers(0, max(1, h - bar - wh)))
        x1, y1 = min(w - 1, x0 + ww), min(h - bar - 1, y0 + wh)
        page = np.full(3, rng.uniform(0.85, 1.0)) if rng.random() < 0.75 else \
            np.full(3, rng.uniform(0.12, 0.25))
        ink = (0.1, 0.1, 0.1) if page[0] > 0.5 else (0.85, 0.85, 0.85)
        title = max(3, int(7 * mm))
        cv2.rectangle(img, (x0 - 1, y0 - 1), (x1 + 1, y1 + 1), (40, 40, 40), 1)
        cv2.rectangle(img, (x0, y0), (x1, y1), _u8c(page), -1)
        cv2.rectangle(img, (x0, y0), (x1, y0 + title), _u8c(rng.uniform(0.1, 0.8, 3)), -1)
        text_block(img, rng, x0 + int(2 * mm), y0 + int(1.5 * mm), x0 + (x1 - x0) // 2,
                   y0 + title - 1, 3.5 * mm, (0.95, 0.95, 0.95), 1, ragged=False)
        top = y0 + title + int(4 * mm)
        u = rng.random()
        if u < 0.2 and x1 - x0 > 40 * mm:  # a picture in the window
            ph, pw = max(1, y1 - top - int(4 * mm)), x1 - x0 - int(8 * mm)
            if ph > 4 and pw > 4:
                img[top:top + ph, x0 + int(4 * mm):x0 + int(4 * mm) + pw] = \
                    _picture(rng, ph, pw, ())
        elif u < 0.45:  # a list: rows with a stripe
            for y in range(top, y1 - int(6 * mm), int(6 * mm)):
                if (y - top) // int(6 * mm) % 2:
                    cv2.rectangle(img, (x0, y - int(4 * mm)), (x1, y + int(2 * mm)),
                                  _u8c(page * 0.9), -1)
            text_block(img, rng, x0 + int(4 * mm), top, x1 - int(4 * mm), y1 - int(3 * mm),
                       2.6 * mm, ink, 1)
        else:  # a document
            text_block(img, rng, x0 + int(6 * mm), top, x1 - int(6 * mm), y1 - int(3 * mm),
                       2.6 * mm, ink, 1)
    return img


def cardboard_marks(img: np.ndarray, rng: np.random.Generator, px_per_m: float) -> np.ndarray:
    """`img` (a cardboard image, centred on each box face) with a strip of tape across the
    middle and a printed shipping label beside it."""
    out = img.copy()
    h, w = out.shape[:2]
    mm = px_per_m / 1000.0
    tw = max(2, int(48 * mm))
    tape = np.clip(out[h // 2 - tw // 2:h // 2 + tw // 2].astype(np.float32) * 1.15 + 12,
                   0, 255)
    out[h // 2 - tw // 2:h // 2 + tw // 2] = tape.astype(np.uint8)
    lw, lh = int(100 * mm), int(60 * mm)
    x0, y0 = w // 2 + int(rng.uniform(10, 60) * mm), h // 2 + tw
    if x0 + lw < w and y0 + lh < h:
        cv2.rectangle(out, (x0, y0), (x0 + lw, y0 + lh), (245, 245, 240), -1)
        text_block(out, rng, x0 + int(4 * mm), y0 + int(3 * mm), x0 + lw - int(4 * mm),
                   y0 + int(36 * mm), 3 * mm, (0.1, 0.1, 0.1), 1)
        _barcode(out, rng, x0 + int(4 * mm), y0 + int(40 * mm), int(60 * mm), int(16 * mm))
    return out


#: clutter kinds (meshes/clutter) with a face image, their roughness and specular level
FACES = {"book": (0.6, 0.05), "book_thick": (0.6, 0.05), "magazine": (0.3, 0.2),
         "notebook": (0.8, 0.02), "keyboard": (0.5, 0.06), "phone": (0.15, 0.5),
         "remote": (0.5, 0.08), "carton": (0.55, 0.06), "tall_box": (0.55, 0.06)}


def face_image(kind: str, rng: np.random.Generator, size_m: tuple[float, float],
               px_per_m: float, photos: Sequence[np.ndarray] = ()) -> np.ndarray:
    """The image of a clutter kind of `FACES` covering its top face (`size_m`: x, y extent)."""
    if kind in ("book", "book_thick"):
        return cover(rng, size_m, px_per_m, "book", photos)
    if kind == "magazine":
        return cover(rng, size_m, px_per_m, "magazine", photos)
    if kind == "notebook":
        return paper(rng, size_m, px_per_m, notebook=rng.random() < 0.6)
    if kind == "keyboard":
        return keyboard(rng, size_m, px_per_m)
    if kind == "phone":
        return phone(rng, size_m, px_per_m)
    if kind == "remote":
        return remote(rng, size_m, px_per_m)
    return cover(rng, size_m, px_per_m, "carton", photos)


#: surfaces of the room with fine detail, as materials.PR_SURFACES (maker, rough, specular)
DETAIL_SURFACES = {"carpet": (carpet, 0.95, 0.01), "speckled": (speckled, 0.45, 0.08)}
