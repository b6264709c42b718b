"""Documented limits (docs/usage.md#input-rules-and-limits): values beyond them are refused
with one line before anything is written, instead of allocating gigabytes or hanging a
renderer."""

from __future__ import annotations

from datagen.errors import InputError

MAX_SIDE = 16384  # pixels, width or height of any image read or written
MAX_PIXELS = 64_000_000  # width x height
MAX_ITEMS = 2_000_000  # items of one run (scenes, images, frames)
MAX_VIEWS = 10_000  # camera views per render scene
MAX_INSTANCES = 64  # object instances per frame (part_label: 1000 x (k + 1) + part in uint16)
MAX_PASTES = 1000  # transmixup pastes per image
MAX_NAME = 200  # characters of a category or object name
MAX_FOCAL_FACTOR = 100.0  # fx, fy at most this many times the larger image side


def check_image_size(width: object, height: object, where: str | None = None,
                     what: str = "image") -> tuple[int, int]:
    """(width, height) as ints: positive integers (not floats, not booleans) within the
    limits."""
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, int):
            raise InputError(f"{what} {name} must be an integer, got {v!r}", where)
        if v <= 0:
            raise InputError(f"{what} {name} must be positive, got {v}", where)
    w, h = int(width), int(height)  # type: ignore[call-overload]
    if w > MAX_SIDE or h > MAX_SIDE or w * h > MAX_PIXELS:
        raise InputError(f"{what} of {w}x{h} pixels is over the limit ({MAX_SIDE} per side, "
                         f"{MAX_PIXELS // 1_000_000} megapixels)", where)
    return w, h


def finite_number(v: object) -> bool:
    """An int or float (not a bool, which is an int to Python) that is finite."""
    import math

    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_intrinsics(fx: float, fy: float, cx: float, cy: float, width: int, height: int,
                     where: str | None = None) -> None:
    """Finite, positive focal lengths up to MAX_FOCAL_FACTOR x the image side; a principal
    point within one image size of the image."""
    vals = (fx, fy, cx, cy)
    if not all(finite_number(v) for v in vals):
        raise InputError(f"intrinsics {list(vals)} must be finite numbers", where)
    side = max(width, height)
    if not (0 < fx <= MAX_FOCAL_FACTOR * side and 0 < fy <= MAX_FOCAL_FACTOR * side):
        raise InputError(f"intrinsics: fx {fx:g} and fy {fy:g} must lie in (0, "
                         f"{MAX_FOCAL_FACTOR:g} x {side}] pixels", where)
    if not (-width <= cx <= 2 * width and -height <= cy <= 2 * height):
        raise InputError(f"intrinsics: principal point ({cx:g}, {cy:g}) is far outside the "
                         f"{width}x{height} image", where)


def check_name(name: object, what: str, where: str | None = None) -> str:
    """A printable name of at most MAX_NAME characters."""
    if not isinstance(name, str) or not name:
        raise InputError(f"{what} must be a non-empty string, got {name!r}", where)
    if len(name) > MAX_NAME:
        raise InputError(f"{what} is {len(name)} characters long (at most {MAX_NAME})", where)
    if not name.isprintable():
        raise InputError(f"{what} {name[:40]!r} holds control characters", where)
    return name
