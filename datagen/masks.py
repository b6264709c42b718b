"""The one mask type every stage uses (`CropMask`) and the COCO encodings (pycocotools RLE,
polygons).

Box convention (one for the whole code base, like detectron2's `BoxMode.XYXY_ABS` on the
integer pixel grid): a box is `(x0, y0, x1, y1)` in pixels, columns x0..x1-1 and rows
y0..y1-1, end-exclusive, so its width is x1 - x0. Formats that want `[x, y, w, h]` (COCO,
BOP) get it from `bbox_xywh` / `CropMask.bbox`; an empty mask has the BOP box [-1, -1, -1, -1].

A mask travels from the renderer to the writers as a crop: the bool pixels of its tight box
and where that box lies in an image of size (H, W). Pixels outside the box are False.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from pycocotools import mask as mask_util

Box = tuple[int, int, int, int]  # (x0, y0, x1, y1), end-exclusive
EMPTY_XYWH = [-1, -1, -1, -1]


def tight_box(mask: np.ndarray) -> Box | None:
    """(x0, y0, x1, y1) of the True pixels of a bool (H, W) array; None when there are none."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if len(rows) == 0:
        return None
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


def bbox_xywh(mask: np.ndarray) -> list[int]:
    """Tight [x, y, w, h] in pixels (BOP convention); [-1, -1, -1, -1] for an empty mask."""
    box = tight_box(mask)
    return list(EMPTY_XYWH) if box is None else [box[0], box[1], box[2] - box[0],
                                                  box[3] - box[1]]


def clip_box(box: Box, shape: tuple[int, int]) -> Box:
    """`box` cut to an image of size (H, W) (possibly empty: x1 <= x0 or y1 <= y0)."""
    h, w = shape
    return max(box[0], 0), max(box[1], 0), min(box[2], w), min(box[3], h)


@dataclass(eq=False)
class CropMask:
    """A bool mask of an (H, W) image kept as the crop over `box` = (x0, y0, x1, y1).

    `crop.shape == (y1 - y0, x1 - x0)`. The box need not be tight (`tight()` makes it so);
    an empty mask has a (0, 0) crop.
    """

    crop: np.ndarray
    box: Box
    shape: tuple[int, int]  # (H, W) of the image
    _area: int | None = field(default=None, repr=False, compare=False)
    _tight: bool = field(default=False, repr=False, compare=False)  # box known to be tight

    def __post_init__(self) -> None:
        x0, y0, x1, y1 = self.box
        if self.crop.shape != (max(y1 - y0, 0), max(x1 - x0, 0)):
            raise ValueError(f"crop {self.crop.shape} does not match box {self.box}")

    @classmethod
    def empty(cls, shape: tuple[int, int]) -> CropMask:
        return cls(np.zeros((0, 0), bool), (0, 0, 0, 0), (int(shape[0]), int(shape[1])), 0,
                   True)

    @classmethod
    def from_full(cls, mask: np.ndarray) -> CropMask:
        """The tight crop of a full-image bool mask."""
        shape = (int(mask.shape[0]), int(mask.shape[1]))
        box = tight_box(mask)
        if box is None:
            return cls.empty(shape)
        x0, y0, x1, y1 = box
        return cls(np.ascontiguousarray(mask[y0:y1, x0:x1]), box, shape, None, True)

    @classmethod
    def from_window(cls, window: np.ndarray, x0: int, y0: int, shape: tuple[int, int],
                    tight: bool = True) -> CropMask:
        """The mask whose pixels inside the box at (x0, y0) of the window's size are
        `window` (bool) and False elsewhere; tightened unless `tight` is False."""
        h, w = window.shape
        m = cls(window, (x0, y0, x0 + w, y0 + h), (int(shape[0]), int(shape[1])))
        return m.tight() if tight else m

    @property
    def area(self) -> int:
        if self._area is None:
            self._area = int(np.count_nonzero(self.crop))
        return self._area

    def tight(self) -> CropMask:
        """The same pixels over their tight box (the box is scanned once per mask)."""
        if self._tight:
            return self
        box = tight_box(self.crop) if self.crop.size else None
        if box is None:
            return CropMask.empty(self.shape)
        bx0, by0, bx1, by1 = box
        if (bx0, by0, bx1, by1) == (0, 0, self.crop.shape[1], self.crop.shape[0]):
            self._tight = True
            return self
        x0, y0 = self.box[0], self.box[1]
        return CropMask(self.crop[by0:by1, bx0:bx1], (x0 + bx0, y0 + by0, x0 + bx1, y0 + by1),
                        self.shape, self._area, True)

    @property
    def bbox(self) -> list[int]:
        """Tight [x, y, w, h] (ints); [-1, -1, -1, -1] when empty."""
        t = self.tight()
        if t.area == 0:
            return list(EMPTY_XYWH)
        x0, y0, x1, y1 = t.box
        return [x0, y0, x1 - x0, y1 - y0]

    def count_in(self, where: np.ndarray) -> int:
        """Pixels of the mask where the bool (H, W) image `where` is True."""
        x0, y0, x1, y1 = self.box
        return int((self.crop & where[y0:y1, x0:x1]).sum()) if self.crop.size else 0

    def full(self) -> np.ndarray:
        """The bool (H, W) mask."""
        out = np.zeros(self.shape, bool)
        x0, y0, x1, y1 = self.box
        if self.crop.size:
            out[y0:y1, x0:x1] = self.crop
        return out

    def window(self, box: Box) -> np.ndarray:
        """The mask's pixels over `box` (inside the image), as a bool array of its size."""
        x0, y0, x1, y1 = box
        out = np.zeros((y1 - y0, x1 - x0), bool)
        a = (max(x0, self.box[0]), max(y0, self.box[1]), min(x1, self.box[2]),
             min(y1, self.box[3]))
        if a[0] < a[2] and a[1] < a[3]:
            out[a[1] - y0:a[3] - y0, a[0] - x0:a[2] - x0] = \
                self.crop[a[1] - self.box[1]:a[3] - self.box[1],
                          a[0] - self.box[0]:a[2] - self.box[0]]
        return out

    def paint(self, image: np.ndarray, value: int | float) -> None:
        """Set `image` (H, W) to `value` on the mask's pixels, in place."""
        if self.crop.size:
            x0, y0, x1, y1 = self.box
            image[y0:y1, x0:x1][self.crop] = value

    def __and__(self, other: np.ndarray) -> CropMask:
        """Intersection with a full-image bool mask (tightened)."""
        x0, y0, x1, y1 = self.box
        return CropMask(self.crop & other[y0:y1, x0:x1], self.box, self.shape).tight()

    def subtract(self, other: CropMask) -> tuple[CropMask, bool]:
        """This mask without `other`'s pixels, and whether any pixel was removed."""
        a = (max(self.box[0], other.box[0]), max(self.box[1], other.box[1]),
             min(self.box[2], other.box[2]), min(self.box[3], other.box[3]))
        if a[0] >= a[2] or a[1] >= a[3]:
            return self, False
        theirs = other.window(a)
        mine = self.crop[a[1] - self.box[1]:a[3] - self.box[1],
                         a[0] - self.box[0]:a[2] - self.box[0]]
        if not (mine & theirs).any():
            return self, False
        crop = self.crop.copy()
        crop[a[1] - self.box[1]:a[3] - self.box[1], a[0] - self.box[0]:a[2] - self.box[0]] &= \
            ~theirs
        return CropMask(crop, self.box, self.shape), True

    @staticmethod
    def union(masks: Sequence[CropMask]) -> CropMask:
        """Pixel union of masks of one image (at least one), over the box that holds them."""
        ms = [m for m in masks if m.crop.size]
        if not ms:
            return CropMask.empty(masks[0].shape)
        if len(ms) == 1:
            return ms[0]
        box = (min(m.box[0] for m in ms), min(m.box[1] for m in ms),
               max(m.box[2] for m in ms), max(m.box[3] for m in ms))
        crop = np.zeros((box[3] - box[1], box[2] - box[0]), bool)
        for m in ms:
            crop[m.box[1] - box[1]:m.box[3] - box[1], m.box[0] - box[0]:m.box[2] - box[0]] |= \
                m.crop
        return CropMask(crop, box, ms[0].shape)

    def rle(self) -> dict:
        """COCO RLE (str counts) of the full-image mask, scanning only the crop."""
        return encode_rle_box(self.crop, self.box[0], self.box[1], *self.shape)

    def polygons(self) -> list[list[float]]:
        """COCO polygons of the mask (see `mask_to_polygons`), in image pixels."""
        polys = mask_to_polygons(self.crop) if self.crop.size else []
        x0, y0 = self.box[0], self.box[1]
        return [[v + (x0 if k % 2 == 0 else y0) for k, v in enumerate(p)] for p in polys]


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


def rle_string_counts(counts: str) -> np.ndarray:
    """The run lengths of a compressed COCO RLE string (pycocotools' rleFrString, written
    out in numpy): ValueError for a string pycocotools would read past its end or turn into
    negative runs (both corrupt its memory)."""
    if not counts:
        return np.zeros(0, np.int64)
    try:
        raw = counts.encode("ascii")
    except UnicodeEncodeError:
        raise ValueError("RLE counts hold non-ASCII characters") from None
    b = np.frombuffer(raw, np.uint8).astype(np.int64) - 48
    if (b < 0).any() or (b > 63).any():
        raise ValueError("RLE counts hold characters outside the RLE alphabet")
    more = (b & 0x20) != 0
    if more[-1]:
        raise ValueError("RLE counts end inside a number")
    ends = np.flatnonzero(~more)
    starts = np.r_[0, ends[:-1] + 1]
    lengths = ends - starts + 1
    if lengths.max() > 7:
        raise ValueError("RLE counts hold a number too large for a mask")
    k = np.arange(len(b)) - np.repeat(starts, lengths)
    x = np.add.reduceat((b & 0x1F) << (5 * k), starts)
    x -= np.where(b[ends] & 0x10, 1 << (5 * lengths), 0)  # sign of the last 5-bit group
    out = x.copy()
    out[3::2] = out[1] + np.cumsum(x[3::2]) if len(x) > 3 else out[3::2]
    out[4::2] = out[2] + np.cumsum(x[4::2]) if len(x) > 4 else out[4::2]
    return out


def segmentation_problem(seg: object, height: int, width: int) -> str | None:
    """What is wrong with a COCO segmentation for an image of height x width, or None:
    the checks that keep malformed input away from pycocotools (huge or NaN polygon
    coordinates and broken RLE strings crash it)."""
    if isinstance(seg, list):
        polys = [p for p in seg if isinstance(p, list)]
        if not polys or len(polys) != len(seg):
            return "polygons must be a list of coordinate lists"
        for p in polys:
            if len(p) < 6 or len(p) % 2:
                return "polygon with fewer than 3 points or an odd number of coordinates"
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p):
                return "polygon coordinates must be numbers"
            a = np.asarray(p, float)
            if not np.isfinite(a).all():
                return "polygon coordinate is NaN or infinite"
            xs, ys = a[0::2], a[1::2]
            if xs.min() < -width or xs.max() > 2 * width or ys.min() < -height or \
                    ys.max() > 2 * height:
                return f"polygon coordinates far outside the {width}x{height} image"
        return None
    if not isinstance(seg, dict) or "counts" not in seg or "size" not in seg:
        return "no usable segmentation (need polygons or RLE with counts and size)"
    size = seg["size"]
    if not (isinstance(size, list) and len(size) == 2 and
            all(isinstance(v, int) and not isinstance(v, bool) for v in size)):
        return f"RLE size {size!r} is not [height, width]"
    if size != [height, width]:
        return f"RLE size {size} differs from the image size [{height}, {width}]"
    counts = seg["counts"]
    if isinstance(counts, list):
        if not all(isinstance(c, int) and not isinstance(c, bool) and c >= 0 for c in counts):
            return "RLE counts must be non-negative integers"
        if any(c > height * width for c in counts):  # (and no int64 overflow below)
            return f"an RLE run is longer than the image's {height * width} pixels"
        runs = np.asarray(counts, np.int64)
    elif isinstance(counts, str):
        try:
            runs = rle_string_counts(counts)
        except ValueError as e:
            return str(e)
        if (runs < 0).any():
            return "RLE counts decode to negative run lengths"
        if (runs > height * width).any():
            return f"an RLE run is longer than the image's {height * width} pixels"
    else:
        return "RLE counts must be a string or a list of integers"
    total = int(runs.sum())  # each run <= H x W: the sum cannot wrap in int64
    if total != height * width:
        return f"RLE runs add up to {total} pixels, not H x W = {height * width}"
    return None


def decode_segmentation(seg: dict | list, height: int, width: int) -> np.ndarray:
    """bool (H, W) mask from COCO RLE (str or list counts) or polygons; ValueError (with the
    problem) for a segmentation that `segmentation_problem` refuses."""
    problem = segmentation_problem(seg, height, width)
    if problem is not None:
        raise ValueError(problem)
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


def decode_or_refuse(seg: object, h: int, w: int, where: str) -> np.ndarray:
    """A COCO segmentation (RLE or polygons) of data a user gave, as a bool mask, checked
    before pycocotools sees it (decode_segmentation: broken RLE would crash it); an
    InputError naming `where` else."""
    from datagen.errors import InputError

    try:
        return decode_segmentation(seg, h, w)  # type: ignore[arg-type]
    except ValueError as e:
        raise InputError(f"{where}: {e}") from None
