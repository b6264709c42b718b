"""DR backgrounds (a solid colour, a multi-colour grid, or a photo from --backgrounds) and
the photo folders of --backgrounds and --textures. Surface materials: datagen.render.materials.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from datagen.io.images import read_image
from datagen.limits import check_image_size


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


#: pixels on each side a photo needs at least (a 1x1 or 4x3 image is no surface to tile)
MIN_PHOTO_SIDE = 16


def check_photos(photos: list[Path], what: str = "background") -> None:
    """Every photo decodes (at 1/8 size: fast) and is at least MIN_PHOTO_SIDE pixels on
    each side, before a run starts."""
    from datagen.errors import InputError

    for p in photos:
        try:
            img = read_image(p, f"{what} image", cv2.IMREAD_REDUCED_COLOR_8)
        except cv2.error:  # OpenCV's reduced decoder asserts on a few pixels
            img = np.zeros((1, 1, 3), np.uint8)
        check_image_size(img.shape[1] * 8, img.shape[0] * 8, str(p), f"{what} image")
        if min(img.shape[:2]) * 8 < 2 * MIN_PHOTO_SIDE:  # small: its exact size
            h, w = read_image(p, f"{what} image").shape[:2]
            if min(w, h) < MIN_PHOTO_SIDE:
                raise InputError(f"{what} image is {w}x{h} pixels: a photo needs at least "
                                 f"{MIN_PHOTO_SIDE} on each side", p)


def checked_photos(folder: Path, what: str) -> list[Path]:
    """The images of a --textures / --backgrounds folder, each checked to decode; one-line
    errors for a missing or empty folder."""
    from datagen.errors import InputError

    if not folder.is_dir():
        raise InputError(f"is a file: name a {what} folder" if folder.exists() else
                         f"{what} folder not found", folder)
    found = photos_in(folder)
    if not found:
        raise InputError(f"{what} folder has no images (.jpg, .png, .bmp)", folder)
    check_photos(found, what)
    return found


def photos_in(folder: Path) -> list[Path]:
    return sorted(p for p in Path(folder).rglob("*") if p.suffix.lower() in PHOTO_EXTS)
