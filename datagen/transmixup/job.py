"""`datagen transmixup`: new instance-segmentation images from a few annotated ones.

Per output image i (rng from SeedSequence([seed, i])): take a base image among the shots and
K ~ U{1..max_pastes} isolated source instances; each is cut out by its box, warped by one
affine (rotation, scale, shear) onto a canvas that holds all of it, placed at a random spot
(its centre inside --region; it may be cut by the image border) and alpha-blended,
X ← (1 − α·m)·X + α·m·X̃, with the anti-aliased warped mask m for the pixels and m ≥ 0.5 for
its label. Every paste lies above what came before: with --occlusion subtract its label is
removed from every earlier mask, and instances left with too little of themselves are
dropped; with keep, earlier masks stay whole (the pasted object is transparent).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from datagen.errors import InputError
from datagen.io.coco import CocoFile, _ann
from datagen.io.dataset import tool_info
from datagen.io.masks import bbox_xywh, encode_rle_box, write_jpg, write_png
from datagen.paths import atomic_write_text
from datagen.run.runner import Job, LocalBackend, run_job
from datagen.transmixup.source import CocoSource, Instance, isolated, load_coco, read_image

log = logging.getLogger(__name__)


class MixConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    coco: str  # absolute path
    images_root: str = ""
    shots: int = Field(10, ge=1)
    num_images: int = Field(100, ge=1)
    max_pastes: int = Field(5, ge=1)
    min_pastes: int = Field(1, ge=1)  # K ~ U{min..max}; the paper's recipe is 1
    alpha: tuple[float, float] = (0.5, 0.75)
    rotate_deg: float = Field(180.0, ge=0)
    scale: tuple[float, float] = (0.6, 1.0)
    shear_deg: float = Field(10.0, ge=0)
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
        if not 0 < self.scale[0]:
            raise ValueError("--scale must be > 0")
        parse_region(self.region, 1, 1)
        return self


def parse_region(text: str, w: int, h: int) -> tuple[str, tuple[int, int, int, int] | None]:
    if text in ("bin", "image"):
        return text, None
    try:
        x, y, rw, rh = (int(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--region {text!r}: expected bin, image or x,y,w,h") from None
    if rw <= 0 or rh <= 0:
        raise ValueError(f"--region {text!r}: width and height must be positive")
    return "box", (x, y, rw, rh)


def pixel_floor(w: int, h: int) -> int:
    """Smallest instance kept, scaled with the resolution (61 px at 640x480)."""
    return max(16, int(round(2e-4 * w * h)))


def min_source_area(w: int, h: int) -> int:
    return max(64, int(round(1e-3 * w * h)))


def isolation_gap(w: int, h: int) -> int:
    return max(2, int(round(0.004 * max(w, h))))


def choose_shots(src: CocoSource, shots: int, seed: int) -> list[int]:
    ids = sorted(src.images)
    if not ids:
        raise InputError("no annotated image of the COCO file is present on disk (looked "
                         f"under {src.images_root})", src.path)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 2**31 - 1]))
    k = min(shots, len(ids))
    return sorted(int(i) for i in rng.choice(ids, size=k, replace=False))


@dataclass
class Paste:
    rgb: np.ndarray  # BGR crop of the source instance's box
    mask: np.ndarray  # float32 0/1 of the same size
    box: tuple[int, int]  # top-left (x, y) of the crop in its source image
    inst: Instance
    image_id: int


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


@dataclass
class Context:
    cfg: MixConfig
    out: Path
    src: CocoSource
    shots: list[int]
    images: dict[int, np.ndarray]  # decoded shot images (BGR)
    sources: list[Paste]
    region: tuple[str, tuple[int, int, int, int] | None]
    base_crops: dict[int, list] = field(default_factory=dict)  # per shot: (crop, box) each


def prepare(cfg: MixConfig, seed: int) -> tuple[CocoSource, list[int], list[Paste]]:
    root = Path(cfg.images_root) if cfg.images_root else None
    first = load_coco(Path(cfg.coco), root, decode=set())
    shots = choose_shots(first, cfg.shots, seed)
    src = load_coco(Path(cfg.coco), root, decode=set(shots))
    sources = []
    for iid in shots:
        im = src.images[iid]
        for inst in isolated(im, min_source_area(im.width, im.height),
                             isolation_gap(im.width, im.height)):
            sources.append((iid, inst))
    if not sources:
        raise InputError(f"no isolated instances in the {len(shots)} shot images (an isolated "
                         "instance is not crowd, not touching the image border, at least "
                         f"{min_source_area(im.width, im.height)} px, and no other instance "
                         "within a few pixels): choose more --shots or other images",
                         cfg.coco)
    return src, shots, [Paste(np.zeros((0, 0, 3), np.uint8), np.zeros((0, 0), np.float32),
                              (0, 0), inst, iid) for iid, inst in sources]


def setup(config: dict, out: Path) -> Context:
    cfg = MixConfig.model_validate(config["mix"])
    src, shots, sources = prepare(cfg, config["seed"])
    images = {iid: read_image(src.images[iid]) for iid in shots}
    for p in sources:  # cut each source out by its box
        crop, (x0, y0, x1, y1) = _crop_of(p.inst.mask)
        p.rgb = images[p.image_id][y0:y1, x0:x1].copy()
        p.mask = crop.astype(np.float32)
        p.box = (x0, y0)
    any_im = src.images[shots[0]]
    crops = {iid: [_crop_of(i.mask) for i in src.images[iid].instances] for iid in shots}
    return Context(cfg, Path(out), src, shots, images, sources,
                   parse_region(cfg.region, any_im.width, any_im.height), crops)


@dataclass
class Layer:
    """One instance of the output image: its label mask as a crop over `box` (x0, y0, x1, y1
    in the image) and its provenance."""

    category: int
    crop: np.ndarray  # bool, (y1 - y0, x1 - x0)
    box: tuple[int, int, int, int]
    area0: int
    iscrowd: bool
    info: dict
    touched: bool = False

    def subtract(self, label: np.ndarray, box: tuple[int, int, int, int]) -> None:
        """Remove `label` (a crop over `box`) from this mask where they overlap."""
        x0, y0 = max(self.box[0], box[0]), max(self.box[1], box[1])
        x1, y1 = min(self.box[2], box[2]), min(self.box[3], box[3])
        if x0 >= x1 or y0 >= y1:
            return
        mine = self.crop[y0 - self.box[1]:y1 - self.box[1], x0 - self.box[0]:x1 - self.box[0]]
        theirs = label[y0 - box[1]:y1 - box[1], x0 - box[0]:x1 - box[0]]
        if (mine & theirs).any():
            mine &= ~theirs
            self.touched = True


def _crop_of(mask: np.ndarray) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    x, y, bw, bh = bbox_xywh(mask)
    return mask[y:y + bh, x:x + bw].copy(), (x, y, x + bw, y + bh)


def _region_box(ctx: Context, base: int, w: int, h: int) -> tuple[int, int, int, int]:
    kind, box = ctx.region
    if kind == "box":
        assert box is not None
        return box
    if kind == "bin":  # the box around the base image's own objects, 10 % larger
        boxes = [b for i, (_, b) in zip(ctx.src.images[base].instances, ctx.base_crops[base],
                                        strict=True) if not i.iscrowd]
        if boxes:
            x0, y0 = min(b[0] for b in boxes), min(b[1] for b in boxes)
            bw = max(b[2] for b in boxes) - x0
            bh = max(b[3] for b in boxes) - y0
            return (int(x0 - 0.1 * bw), int(y0 - 0.1 * bh), int(1.2 * bw), int(1.2 * bh))
    return (0, 0, w, h)


def paste_one(img: np.ndarray, p: Paste, A: np.ndarray, cw: int, ch: int, x0: int, y0: int,
              alpha: float) -> tuple[np.ndarray, tuple[int, int, int, int]] | None:
    """Warp `p` with A onto a (ch, cw) canvas, blend it into `img` (in place) with its
    top-left at (x0, y0). Returns the label crop (m >= 0.5) and its box (x0, y0, x1, y1)
    in the image, or None if nothing lands inside the image."""
    h, w = img.shape[:2]
    ix0, iy0, ix1, iy1 = max(x0, 0), max(y0, 0), min(x0 + cw, w), min(y0 + ch, h)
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
    return label, (ix0, iy0, ix1, iy1)


def _clean(mask: np.ndarray, min_fragment: int) -> np.ndarray:
    """Remove connected pieces smaller than `min_fragment` pixels."""
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 2:
        return mask if n < 2 or stats[1, cv2.CC_STAT_AREA] >= min_fragment else \
            np.zeros_like(mask)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= min_fragment
    return keep[lab]


def work(ctx: Context, index: int, rng: np.random.Generator) -> dict:
    cfg = ctx.cfg
    base = ctx.shots[int(rng.integers(len(ctx.shots)))]
    img = ctx.images[base].copy()
    h, w = img.shape[:2]
    layers = []
    for i, (crop, box) in zip(ctx.src.images[base].instances, ctx.base_crops[base], strict=True):
        layers.append(Layer(i.category, crop.copy(), box, int(crop.sum()), i.iscrowd,
                            {"source_image_id": base, "source_ann_id": i.ann_id,
                             "affine": None, "alpha": None, "depth_order": 0}))
    rx, ry, rw, rh = _region_box(ctx, base, w, h)
    k = int(rng.integers(cfg.min_pastes, cfg.max_pastes + 1))
    for order in range(1, k + 1):
        p = ctx.sources[int(rng.integers(len(ctx.sources)))]
        A, cw, ch = affine(rng, cfg, p.rgb.shape[1], p.rgb.shape[0])
        cx, cy = rng.uniform(rx, rx + rw), rng.uniform(ry, ry + rh)
        x0, y0 = int(round(cx - cw / 2)), int(round(cy - ch / 2))
        alpha = float(rng.uniform(*cfg.alpha))
        res = paste_one(img, p, A, cw, ch, x0, y0, alpha)
        if res is None:
            continue
        label, box = res
        if cfg.occlusion == "subtract":
            for lay in layers:
                lay.subtract(label, box)
        A_img = A.copy()
        A_img[:, 2] += (x0, y0)  # patch (source box) -> output image pixels
        layers.append(Layer(p.inst.category, label, box, int(label.sum()), False,
                            {"source_image_id": p.image_id, "source_ann_id": p.inst.ann_id,
                             "source_box_xy": list(p.box),
                             "affine": [[float(v) for v in row] for row in A_img],
                             "alpha": alpha, "depth_order": order}))
    floor = pixel_floor(w, h)
    instances = []
    for lay in layers:
        crop = _clean(lay.crop, max(4, floor // 4)) if lay.touched else lay.crop
        px = int(crop.sum())
        if px == 0 or (not lay.iscrowd and (px < floor or px < cfg.min_visible * lay.area0)):
            continue
        x, y, bw, bh = bbox_xywh(crop)
        x, y = x + lay.box[0], y + lay.box[1]
        sub = crop[y - lay.box[1]:y - lay.box[1] + bh, x - lay.box[0]:x - lay.box[0] + bw]
        instances.append({"category_id": lay.category, "iscrowd": int(lay.iscrowd),
                          "mask": encode_rle_box(sub, x, y, h, w),
                          "occluded_fraction": 1.0 - px / lay.area0 if lay.area0 else 0.0,
                          **lay.info})
    name = f"images/{index:06d}.{cfg.image_format}"
    (write_jpg if cfg.image_format == "jpg" else write_png)(ctx.out / name, img)
    return {"index": index, "file_name": name, "width": w, "height": h, "base_image_id": base,
            "pastes": k, "instances": instances}


def _write_coco(out: Path, records, categories: list[dict], info: dict) -> dict:  # noqa: ANN001
    """coco/objects.json from the records, one at a time (ids from 1, area/bbox from the
    final masks)."""
    f = CocoFile(out / "coco" / "objects.json", {**info, "view": "objects"}, categories)
    images: list[dict] = []
    n_pasted = 0
    for r in records:
        iid = len(images) + 1
        images.append({"id": iid, "file_name": r["file_name"], "width": r["width"],
                       "height": r["height"], "license": 1,
                       "base_image_id": r["base_image_id"]})
        for inst in r["instances"]:
            extra = {k: v for k, v in inst.items() if k not in ("category_id", "mask",
                                                                "iscrowd")}
            a = _ann(f.n + 1, iid, inst["category_id"], inst["mask"], "rle", **extra)
            a["iscrowd"] = inst["iscrowd"]
            f.add(a)
            n_pasted += a["depth_order"] > 0
    f.close(images)
    return {"images": len(images), "annotations": f.n, "pasted": int(n_pasted)}


def run_transmixup(cfg: MixConfig, out: Path, seed: int, workers: int = 1,
                   resume: bool = False, command: str = "datagen transmixup") -> dict:
    src, shots, sources = prepare(cfg, seed)  # input errors surface before any output
    for iid in shots:
        read_image(src.images[iid])
    job = Job(name="transmixup", out=Path(out), seed=seed, n_items=cfg.num_images,
              config={"mix": cfg.model_dump(mode="json"), "seed": seed}, setup=setup,
              work=work, unit="images")
    records, stats = run_job(job, LocalBackend(workers), resume)
    info = {**tool_info(command, seed), "arguments": cfg.model_dump(mode="json")}
    counts = _write_coco(Path(out), records, src.categories, info)
    manifest = {"tool": "datagen", "command": command, "seed": seed,
                "config": cfg.model_dump(mode="json"),
                "shots": [{"image_id": i, "file_name": str(src.images[i].path.relative_to(
                    src.images_root)) if src.images[i].path.is_relative_to(src.images_root)
                    else str(src.images[i].path)} for i in shots],
                "sources": len(sources), "categories": src.categories,
                "input": {"images_missing": src.missing, "images_unannotated": src.unannotated},
                "counts": counts, "files": {"coco": ["coco/objects.json"]}}
    atomic_write_text(Path(out) / "dataset.json", json.dumps(manifest, indent=2,
                                                             sort_keys=True))
    manifest["run"] = stats
    return manifest


def write_templates(coco: Path, out: Path, shots: int, seed: int,
                    images_root: Path | None = None) -> dict:
    """Per category: each isolated instance of the shot images as a centred square patch
    (RGBA, alpha = mask) and its mask, plus `templates.json`."""
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise InputError("output folder is not empty", out)
    cfg = MixConfig(coco=str(coco), images_root=str(images_root or ""), shots=shots)
    src, shot_ids, sources = prepare(cfg, seed)
    names = {c["id"]: c["name"] for c in src.categories}
    entries = []
    images = {iid: read_image(src.images[iid]) for iid in shot_ids}
    for p in sources:
        m = p.inst.mask
        x, y, bw, bh = bbox_xywh(m)
        side = int(max(bw, bh))
        patch = np.zeros((side, side, 4), np.uint8)
        ox, oy = (side - bw) // 2, (side - bh) // 2
        crop = images[p.image_id][y:y + bh, x:x + bw]
        cm = m[y:y + bh, x:x + bw]
        patch[oy:oy + bh, ox:ox + bw, :3][cm] = crop[cm]
        patch[oy:oy + bh, ox:ox + bw, 3] = cm.astype(np.uint8) * 255
        folder = f"{p.inst.category:03d}_{names[p.inst.category]}"
        stem = f"{folder}/img{p.image_id}_ann{p.inst.ann_id}"
        write_png(out / f"{stem}.png", patch)
        write_png(out / f"{stem}_mask.png", patch[..., 3])
        entries.append({"category_id": p.inst.category, "category": names[p.inst.category],
                        "file": f"{stem}.png", "mask": f"{stem}_mask.png",
                        "source_image_id": p.image_id, "source_ann_id": p.inst.ann_id,
                        "source_bbox": [int(x), int(y), int(bw), int(bh)],
                        "area": int(m.sum()), "size": side})
    manifest = {"coco": str(coco), "seed": seed, "shots": shot_ids,
                "categories": src.categories, "templates": entries}
    atomic_write_text(out / "templates.json", json.dumps(manifest, indent=2))
    return manifest
