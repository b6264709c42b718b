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
    """Outer contours as COCO polygons; drops those under 3 points (a 4-number list would be
    read as a box, and < 3 points are discarded by detectron2 and mmdet)."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_SIMPLE)
    polys = []
    for c in contours:
        if len(c) >= 3:
            polys.append([float(x) for x in c.reshape(-1)])
    return polys


def bbox_xywh(mask: np.ndarray) -> list[int]:
    """Tight [x, y, w, h] in pixels (BOP convention); [-1, -1, -1, -1] for an empty mask."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return [-1, -1, -1, -1]
    return [int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1),
            int(ys.max() - ys.min() + 1)]


def write_png(path: Path, img: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError(f"PNG encoding failed for {path}")
    atomic_write_bytes(path, buf.tobytes())


def write_jpg(path: Path, img: np.ndarray, quality: int = 95) -> None:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError(f"JPEG encoding failed for {path}")
    atomic_write_bytes(path, buf.tobytes())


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
