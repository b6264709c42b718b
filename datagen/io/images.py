"""Image files: PNG and JPEG writers (atomic), a background writer thread, image sizes."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from datagen.paths import atomic_write_bytes

#: the PNG row filter off (OpenCV >= 4.12 has the flag; older ones, e.g. 4.11, which pip
#: picks beside bpy's numpy < 2, always filter: the same pixels, other bytes)
_FLAGS: list[int | None] = [getattr(cv2, "IMWRITE_PNG_FILTER", None),
                            getattr(cv2, "IMWRITE_PNG_FILTER_NONE", None)]
_NO_FILTER: list[int] = [int(f) for f in _FLAGS if f is not None] if None not in _FLAGS else []


def write_png(path: Path, img: np.ndarray) -> None:
    """PNG at zlib level 1 (OpenCV's default). Single-channel 8-bit images (masks, label
    images: long runs of a few values) skip PNG's row filter: at 1280x720 a BOP mask then
    encodes in 1.4 instead of 1.65 ms and takes 2.0 instead of 3.7 KB."""
    params = _NO_FILTER if img.dtype == np.uint8 and img.ndim == 2 else []
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(img), params)
    if not ok:
        raise RuntimeError(f"PNG encoding failed for {path}")
    atomic_write_bytes(path, buf.tobytes())


def write_jpg(path: Path, img: np.ndarray, quality: int = 95) -> None:
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(img),
                           [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError(f"JPEG encoding failed for {path}")
    atomic_write_bytes(path, buf.tobytes())


class BackgroundWriter:
    """Encodes and writes images on one helper thread (OpenCV's encoders and file I/O release
    the GIL, so this overlaps with rendering). `wait()` blocks until every submitted file is
    on disk and re-raises the first error: call it before writing an item's done record."""

    def __init__(self) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="datagen-writer")
        self._pending: list = []

    def png(self, path: Path, img: np.ndarray) -> None:
        self._pending.append(self._pool.submit(write_png, path, img))

    def jpg(self, path: Path, img: np.ndarray, quality: int = 95) -> None:
        self._pending.append(self._pool.submit(write_jpg, path, img, quality))

    def wait(self) -> None:
        pending, self._pending = self._pending, []
        for f in pending:
            f.result()

    def close(self) -> None:
        self.wait()
        self._pool.shutdown()


def _truncated_jpeg(path: Path) -> bool:
    """A JPEG whose end-of-image marker is missing: OpenCV decodes it anyway (the missing
    rows grey), so it is checked here."""
    with open(path, "rb") as f:
        if f.read(2) != b"\xff\xd8":
            return False
        f.seek(0, 2)
        f.seek(max(f.tell() - 64, 0))
        tail = f.read().rstrip(b"\x00\r\n ")
    return not tail.endswith(b"\xff\xd9")


def image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) of an image file from its header (PNG) or by decoding; None if
    unreadable."""
    try:
        with open(path, "rb") as f:
            head = f.read(24)
    except OSError:
        return None
    if head[:8] == b"\x89PNG\r\n\x1a\n":
        return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        return None
    return img.shape[1], img.shape[0]


def read_image(path: Path, what: str = "image", flags: int = cv2.IMREAD_COLOR) -> np.ndarray:
    """An image decoded with OpenCV (BGR for colour); InputError when it is missing, empty,
    undecodable or a truncated JPEG."""
    from datagen.errors import InputError

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{what} missing", path)
    if path.stat().st_size == 0:
        raise InputError(f"{what} is an empty file", path)
    img = cv2.imread(str(path), flags)
    if img is None:
        raise InputError(f"{what} cannot be decoded (corrupt or not an image)", path)
    if _truncated_jpeg(path):
        raise InputError(f"{what} is a truncated JPEG (no end-of-image marker)", path)
    return img


def depth_png(depth_m: np.ndarray, depth_scale: float) -> np.ndarray:
    """uint16 depth image (mm = value x depth_scale, 0 = no measurement) of metres."""
    mm = np.round(depth_m * 1000.0 / depth_scale)
    return np.clip(mm, 0, 65535).astype(np.uint16)
