"""TransMixup (TrInSeg, Alg. 1): new instance-segmentation images from a few annotated ones.

Per output image: take a base image among the shots and K ~ U{min..max} isolated source
instances; each is cut out by its box, warped by one affine (rotation, scale, shear) onto a
canvas that holds all of it, placed at a random spot (its centre inside the region; it may be
cut by the image border) and alpha-blended, X <- (1 - a*m)*X + a*m*X~, with the
anti-aliased warped mask m for the pixels and m >= 0.5 for its label. Every paste lies above
what came before: with occlusion "subtract" its label is removed from every earlier mask,
and instances left with too little of themselves are dropped; with "keep", earlier masks stay
whole (the pasted object is transparent).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from datagen.errors import InputError
from datagen.limits import MAX_ITEMS, MAX_PASTES
from datagen.masks import Box, CropMask, clip_box
from datagen.run.seeds import Streams
from datagen.transmixup.source import CocoSource, Instance, isolated, load_coco

log = logging.getLogger(__name__)


class MixConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=False)

    coco: str  # absolute path
    images_root: str = ""
    shots: int = Field(10, ge=1, le=100_000)
    num_images: int = Field(100, ge=1, le=MAX_ITEMS)
    max_pastes: int = Field(5, ge=1, le=MAX_PASTES)
    min_pastes: int = Field(1, ge=1)  # K ~ U{min..max}; the paper's recipe is 1
    alpha: tuple[float, float] = (0.5, 0.75)
    rotate_deg: float = Field(180.0, ge=0, le=180)
    scale: tuple[float, float] = (0.6, 1.0)
    shear_deg: float = Field(10.0, ge=0, lt=90)
    region: str = "bin"  # bin | image | x,y,w,h
    occlusion: Literal["subtract", "keep"] = "subtract"
    min_visible: float = Field(0.2, ge=0, le=1)
    image_format: Literal["jpg", "png"] = "jpg"

    @model_validator(mode="after")
    def _check(self) -> MixConfig:
        if self.min_pastes > self.max_pastes:
            raise ValueError(f"min_pastes {self.min_pastes} > max_pastes {self.max_pastes}")
        for name in ("alpha", "scale"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"--{name}: min {lo} > max {hi}")
        if not 0 < self.alpha[0] <= self.alpha[1] <= 1:
            raise ValueError("--alpha must satisfy 0 < lo <= hi <= 1")
        if not 0 < self.scale[0] <= self.scale[1] <= 10:
            raise ValueError("--scale must satisfy 0 < lo <= hi <= 10")
        parse_region(self.region)
        return self


Region = tuple[Literal["bin", "image", "box"], Box | None]


def parse_region(text: str) -> Region:
    """bin, image, or x,y,w,h (pixels) as a box (datagen.masks convention)."""
    if text in ("bin", "image"):
        return text, None  # type: ignore[return-value]
    try:
        x, y, rw, rh = (int(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--region {text!r}: expected bin, image or x,y,w,h") from None
    if rw <= 0 or rh <= 0:
        raise ValueError(f"--region {text!r}: width and height must be positive")
    return "box", (x, y, x + rw, y + rh)


def region_box(region: Region, base: Sequence[Instance], w: int, h: int) -> Box:
    """Where paste centres go in a base image: the given box; for "bin" the box around the
    base image's own (non-crowd) objects, 10 % larger on each side; else the whole image."""
    kind, box = region
    if kind == "box":
        assert box is not None
        return box
    boxes = [i.mask.box for i in base if not i.iscrowd]
    if kind == "bin" and boxes:
        x0, y0 = min(b[0] for b in boxes), min(b[1] for b in boxes)
        x1, y1 = max(b[2] for b in boxes), max(b[3] for b in boxes)
        bw, bh = x1 - x0, y1 - y0
        return (int(x0 - 0.1 * bw), int(y0 - 0.1 * bh), int(x0 - 0.1 * bw) + int(1.2 * bw),
                int(y0 - 0.1 * bh) + int(1.2 * bh))
    return (0, 0, w, h)


def pixel_floor(w: int, h: int) -> int:
    """Smallest instance kept, scaled with the resolution (61 px at 640x480)."""
    return max(16, int(round(2e-4 * w * h)))


def min_source_area(w: int, h: int) -> int:
    return max(64, int(round(1e-3 * w * h)))


def isolation_gap(w: int, h: int) -> int:
    return max(2, int(round(0.004 * max(w, h))))


def choose_shots(src: CocoSource, shots: int, seed: int) -> list[int]:
    """`shots` annotated images with their files on disk (all of them when there are fewer:
    `warn_few_shots` says so)."""
    ids = sorted(src.images)
    if not ids:
        raise InputError("no annotated image of the COCO file is present on disk (looked "
                         f"under {src.images_root})", src.path)
    rng = Streams(seed, 0).rng("shots")  # a draw of the run, beside item 0's own purposes
    k = min(shots, len(ids))
    return sorted(int(i) for i in rng.choice(ids, size=k, replace=False))


def warn_few_shots(asked: int, got: int, coco: str | Path) -> None:
    if got < asked:
        log.warning("--shots %d: %s has only %d annotated image%s with %s file on disk; "
                    "using %s", asked, coco, got, "s" if got != 1 else "",
                    "their" if got != 1 else "its", f"all {got}" if got != 1 else "it")


@dataclass
class Paste:
    """A source instance cut out by its box: pixels and mask of that box."""

    inst: Instance
    image_id: int
    rgb: np.ndarray | None = None  # BGR pixels of the instance's box
    mask: np.ndarray | None = None  # float32 0/1 of the same size

    @property
    def box_xy(self) -> tuple[int, int]:
        """Top-left (x, y) of the crop in its source image."""
        return self.inst.mask.box[0], self.inst.mask.box[1]

    def cut(self, image: np.ndarray) -> None:
        x0, y0, x1, y1 = self.inst.mask.box
        self.rgb = image[y0:y1, x0:x1].copy()
        self.mask = self.inst.mask.crop.astype(np.float32)


def sources_of(cfg: MixConfig, seed: int) -> tuple[CocoSource, list[int], list[Paste]]:
    """The COCO file read, the shot images chosen, and their isolated instances."""
    root = Path(cfg.images_root) if cfg.images_root else None
    first = load_coco(Path(cfg.coco), root, decode=set())
    shots = choose_shots(first, cfg.shots, seed)
    src = load_coco(Path(cfg.coco), root, decode=set(shots))
    sources = []
    for iid in shots:
        im = src.images[iid]
        for inst in isolated(im, min_source_area(im.width, im.height),
                             isolation_gap(im.width, im.height)):
            sources.append(Paste(inst, iid))
    if not sources:
        im = src.images[shots[0]]
        raise InputError(f"no isolated instances in the {len(shots)} shot images (an isolated "
                         "instance is not crowd, not touching the image border, at least "
                         f"{min_source_area(im.width, im.height)} px, and no other instance "
                         "within a few pixels): choose more --shots or other images",
                         cfg.coco)
    return src, shots, sources


def affine(rng: np.random.Generator, cfg: MixConfig, w: int, h: int
           ) -> tuple[np.ndarray, int, int]:
    """2x3 patch -> canvas transform (rotation · shear · scale about the patch centre) and the
    canvas size that holds the whole warped patch."""
    th = np.radians(rng.uniform(-cfg.rotate_deg, cfg.rotate_deg))
    sh = np.tan(np.radians(rng.uniform(-cfg.shear_deg, cfg.shear_deg)))
    s = rng.uniform(*cfg.scale)
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    M = R @ np.array([[1.0, sh], [0.0, 1.0]]) * s
    c = np.array([(w - 1) / 2, (h - 1) / 2])
    # q = M (p - c) + c + d maps patch pixel centres p to canvas pixel centres; d is an
    # integer shift that puts the whole warped patch extent inside the canvas (so the
    # identity transform is pixel exact)
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
    warped = (corners - c) @ M.T + c
    d = np.ceil(-0.5 - warped.min(0) - 1e-9)
    size = np.ceil(warped.max(0) + d + 0.5 - 1e-9)
    A = np.hstack([M, (c - M @ c + d)[:, None]])
    return A, int(size[0]), int(size[1])


def paste_one(img: np.ndarray, p: Paste, A: np.ndarray, cw: int, ch: int, x0: int, y0: int,
              alpha: float) -> CropMask | None:
    """Warp `p` with A onto a (ch, cw) canvas, blend it into `img` (in place) with its
    top-left at (x0, y0). Returns the label (m >= 0.5) as a mask of the image, or None if
    nothing lands inside the image."""
    assert p.rgb is not None and p.mask is not None
    h, w = img.shape[:2]
    ix0, iy0, ix1, iy1 = clip_box((x0, y0, x0 + cw, y0 + ch), (h, w))
    if ix0 >= ix1 or iy0 >= iy1:
        return None
    # shift the warp so only the part of the canvas inside the image is computed
    Ash = A.copy()
    Ash[:, 2] -= (ix0 - x0, iy0 - y0)
    size = (ix1 - ix0, iy1 - iy0)
    rgb = cv2.warpAffine(p.rgb, Ash, size, flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
    m = cv2.warpAffine(p.mask, Ash, size, flags=cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    label = m >= 0.5
    if not label.any():
        return None
    roi = img[iy0:iy1, ix0:ix1]
    a = (alpha * m)[..., None]
    roi[:] = (roi * (1.0 - a) + rgb * a + 0.5).astype(np.uint8)
    return CropMask(label, (ix0, iy0, ix1, iy1), (h, w))


@dataclass
class Layer:
    """One instance of the output image: its label mask and its provenance."""

    category: int
    mask: CropMask
    area0: int
    iscrowd: bool
    info: dict
    touched: bool = False

    def subtract(self, label: CropMask) -> None:
        """Remove `label` (a later paste, on top) from this mask where they overlap."""
        self.mask, hit = self.mask.subtract(label)
        self.touched |= hit


def drop_fragments(mask: CropMask, min_fragment: int) -> CropMask:
    """The mask without connected pieces smaller than `min_fragment` pixels."""
    if not mask.crop.size:
        return mask
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.crop.astype(np.uint8),
                                                        connectivity=8)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_fragment
    if keep[1:].all():
        return mask
    return CropMask(keep[np.asarray(lab, np.intp)], mask.box, mask.shape).tight()
