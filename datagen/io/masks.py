"""Mask encodings shared by the writers and `validate` (pycocotools RLE, polygons, PNG)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from pycocotools import mask as mask_util

from datagen.paths import atomic_write_bytes


def encode_rle(mask: np.ndarray) -> dict:
    """COCO RLE of a bool (H, W) mask, `counts` as str (json-serialisable)."""
    rle = mask_util.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": [int(rle["size"][0]), int(rle["size"][1])],
            "counts": rle["counts"].decode("ascii")}


def encode_rle_box(crop: np.ndarray, x: int, y: int, height: int, width: int) -> dict:
    """`encode_rle` of a (height, width) mask that is zero outside `crop`, whose top-left
    pixel is at column x, row y — without building the full mask. COCO RLE runs go down
    each column (column-major order); only the crop is scanned."""
    hc, wc = crop.shape
    strip = np.zeros((wc, hc + 2), bool)  # row k = image column x + k, padded top and bottom
    strip[:, 1:hc + 1] = crop.T
    flat = strip.ravel()
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1  # run boundaries, alternating 0->1, 1->0
    col, row = np.divmod(change, hc + 2)
    pos = (col + x).astype(np.int64) * height + (row - 1 + y)  # column-major index in the image
    starts, ends = pos[0::2], pos[1::2]  # runs of ones, end-exclusive
    if len(starts) > 1:  # a run down to the bottom row continues at the top of the next column
        keep = np.r_[True, starts[1:] != ends[:-1]]
        starts, ends = starts[keep], ends[np.r_[keep[1:], True]]
    total = height * width
    if len(starts) == 0:
        counts = [total]
    else:
        runs = np.empty(2 * len(starts) + 1, np.int64)  # zeros, ones, zeros, ..., zeros
        runs[0] = starts[0]
        runs[1:-1:2] = ends - starts
        runs[2:-1:2] = starts[1:] - ends[:-1]
        runs[-1] = total - ends[-1]
        counts = runs.tolist()
        if counts[-1] == 0:
            counts.pop()
    rle = mask_util.frPyObjects({"size": [height, width], "counts": counts}, height, width)
    return {"size": [int(height), int(width)], "counts": rle["counts"].decode("ascii")}


def decode_segmentation(seg: dict | list, height: int, width: int) -> np.ndarray:
    """bool (H, W) mask from COCO RLE (str or list counts) or polygons."""
    if isinstance(seg, list):
        rles = mask_util.frPyObjects(seg, height, width)
        rle = mask_util.merge(rles)
    elif isinstance(seg.get("counts"), list):
        rle = mask_util.frPyObjects(seg, height, width)
    else:
        rle = {"size": seg["size"], "counts": seg["counts"].encode("ascii")}
    return mask_util.decode(rle).astype(bool)


def rle_area_bbox(rle: dict) -> tuple[int, list[float]]:
    r = {"size": rle["size"], "counts": rle["counts"].encode("ascii")}
    return int(mask_util.area(r)), [float(x) for x in mask_util.toBbox(r)]


def mask_to_polygons(mask: np.ndarray) -> list[list[float]]:
    """Outer contours as COCO polygons (vertices at pixel centres). Degenerate contours —
    under 3 points or under one pixel of area: one-pixel-wide lines and dots, which
    rasterize to nothing (and a 4-number list would be read as a box) — become the box
    around their pixels."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_SIMPLE)
    polys = []
    for c in contours:
        pts = c.reshape(-1, 2)
        if len(pts) >= 3 and cv2.contourArea(c) >= 1.0:
            polys.append([float(x) for x in pts.reshape(-1)])
        else:
            (x0, y0), (x1, y1) = pts.min(0) - 0.5, pts.max(0) + 0.5
            polys.append([float(v) for v in (x0, y0, x1, y0, x1, y1, x0, y1)])
    return polys


def bbox_xywh(mask: np.ndarray) -> list[int]:
    """Tight [x, y, w, h] in pixels (BOP convention); [-1, -1, -1, -1] for an empty mask."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if len(rows) == 0:
        return [-1, -1, -1, -1]
    return [int(cols[0]), int(rows[0]), int(cols[-1] - cols[0] + 1),
            int(rows[-1] - rows[0] + 1)]


def write_png(path: Path, img: np.ndarray) -> None:
    """PNG at zlib level 1 (OpenCV's default). Single-channel 8-bit images (masks, label
    images: long runs of a few values) skip PNG's row filter: at 1280x720 a BOP mask then
    encodes in 1.4 instead of 1.65 ms and takes 2.0 instead of 3.7 KB."""
    params = [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE] \
        if img.dtype == np.uint8 and img.ndim == 2 else []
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


def image_size(path: Path) -> tuple[int, int] | None:
    """(width, height) of an image file from its header (PNG) or by decoding; None if unreadable."""
    with open(path, "rb") as f:
        head = f.read(24)
    if head[:8] == b"\x89PNG\r\n\x1a\n":
        return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        return None
    return img.shape[1], img.shape[0]
