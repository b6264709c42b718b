"""Procedural textures and backgrounds (numpy only, deterministic, cached as PNG).

The PR room's surfaces use fixed textures (wood table, tiled floor, plaster walls); DR draws
random ones (grids, stripes, noise, checkers) and random backgrounds (solid colour, a
multi-colour grid, or a photo from --backgrounds).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from datagen.io.images import read_image, write_png
from datagen.limits import check_image_size
from datagen.paths import cache_dir

SIZE = 256


def _noise(rng: np.random.Generator, size: int, scale: int) -> np.ndarray:
    """Smooth value noise in [0, 1]."""
    small = rng.random((max(2, size // scale), max(2, size // scale)))
    return cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC).clip(0, 1)


def wood(rng: np.random.Generator, size: int = SIZE) -> np.ndarray:
    y, x = np.mgrid[0:size, 0:size] / size
    rings = np.sin((x * 3 + _noise(rng, size, 32) * 2.5) * 2 * np.pi * 6) * 0.5 + 0.5
    grain = _noise(rng, size, 4) * 0.25
    base = np.array([150, 100, 60]) / 255.0
    v = (0.75 + 0.2 * rings[..., None] - grain[..., None])
    return (np.clip(base * v * 1.3, 0, 1) * 255).astype(np.uint8)


def tiles(rng: np.random.Generator, size: int = SIZE, n: int = 4) -> np.ndarray:
    img = np.zeros((size, size, 3), float)
    step = size // n
    tile = np.array([0.85, 0.83, 0.78])
    for i in range(n):
        for j in range(n):
            shade = 0.78 + 0.1 * rng.random()
            img[i * step:(i + 1) * step, j * step:(j + 1) * step] = tile * shade
    grout = (np.arange(size) % step < 3)
    img[grout, :] = 0.45
    img[:, grout] = 0.45
    img *= (0.93 + 0.07 * _noise(rng, size, 8))[..., None]
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)


def plaster(rng: np.random.Generator, size: int = SIZE) -> np.ndarray:
    base = np.array([0.80, 0.79, 0.74])
    v = 0.9 + 0.08 * _noise(rng, size, 16) + 0.04 * _noise(rng, size, 3)
    return (np.clip(base * v[..., None], 0, 1) * 255).astype(np.uint8)


def random_pattern(rng: np.random.Generator, size: int = SIZE) -> np.ndarray:
    """A DR texture: colour grid, stripes, checkers or coloured noise."""
    kind = rng.integers(4)
    c = rng.random((6, 3))
    if kind == 0:  # multi-colour grid
        n = int(rng.integers(3, 9))
        idx = rng.integers(0, 6, (n, n))
        img = cv2.resize(c[idx], (size, size), interpolation=cv2.INTER_NEAREST)
    elif kind == 1:  # stripes
        period = int(rng.integers(8, 48))
        band = (np.arange(size) // period) % 2
        img = np.where(band[:, None, None] == 1, c[0], c[1]) * np.ones((size, size, 1))
        if rng.random() < 0.5:
            img = img.transpose(1, 0, 2)
    elif kind == 2:  # checkers
        period = int(rng.integers(8, 64))
        y, x = np.mgrid[0:size, 0:size] // period
        img = np.where(((x + y) % 2 == 0)[..., None], c[0], c[1])
    else:  # coloured noise
        img = np.stack([_noise(rng, size, int(rng.integers(4, 32))) for _ in range(3)], axis=-1)
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)


def texture_file(name: str, make: Callable[[], np.ndarray]) -> Path:
    """The PNG of texture `name`, made (RGB, by `make`) only the first time; same name, same
    content."""
    path = cache_dir() / "textures" / f"{name}.png"
    if not path.exists():
        write_png(path, make()[..., ::-1])
    return path


def pr_textures() -> dict[str, Path]:
    """The PR room's fixed textures (seeded: the same on every machine)."""
    return {"table": texture_file("pr_wood", lambda: wood(np.random.default_rng(11))),
            "floor": texture_file("pr_tiles", lambda: tiles(np.random.default_rng(12))),
            "wall": texture_file("pr_plaster", lambda: plaster(np.random.default_rng(13)))}


def dr_texture(rng: np.random.Generator) -> Path:
    """One of a fixed bank of 32 DR textures (cached once, chosen per use)."""
    k = int(rng.integers(32))
    return texture_file(f"dr_{k:02d}", lambda: random_pattern(np.random.default_rng(1000 + k)))


def background(rng: np.random.Generator, width: int, height: int,
               photos: list[Path]) -> tuple[np.ndarray, str]:
    """(RGB background, kind): a solid colour, a multi-colour grid, or a photo."""
    kinds = ["solid", "grid"] + (["photo"] * 2 if photos else [])
    kind = kinds[int(rng.integers(len(kinds)))]
    if kind == "solid":
        return np.broadcast_to((rng.random(3) * 255).astype(np.uint8),
                               (height, width, 3)).copy(), kind
    if kind == "grid":
        n = int(rng.integers(4, 16))
        cells = (rng.random((n, n * width // max(height, 1) + 1, 3)) * 255).astype(np.uint8)
        return cv2.resize(cells, (width, height), interpolation=cv2.INTER_NEAREST), kind
    path = photos[int(rng.integers(len(photos)))]
    img = read_image(path, "background image")
    h, w = img.shape[:2]
    s = max(width / w, height / h)  # cover, then crop a random window
    img = cv2.resize(img, (int(np.ceil(w * s)), int(np.ceil(h * s))),
                     interpolation=cv2.INTER_AREA)
    y0 = int(rng.integers(0, img.shape[0] - height + 1))
    x0 = int(rng.integers(0, img.shape[1] - width + 1))
    return np.ascontiguousarray(img[y0:y0 + height, x0:x0 + width, ::-1]), kind


PHOTO_EXTS = (".jpg", ".jpeg", ".png", ".bmp")


def check_photos(photos: list[Path]) -> None:
    """Every background photo decodes (at 1/8 size: fast), before a run starts."""
    for p in photos:
        img = read_image(p, "background image", cv2.IMREAD_REDUCED_COLOR_8)
        check_image_size(img.shape[1] * 8, img.shape[0] * 8, str(p), "background image")


def photos_in(folder: Path) -> list[Path]:
    return sorted(p for p in Path(folder).rglob("*") if p.suffix.lower() in PHOTO_EXTS)
