"""Reading a real-world COCO instance file strictly: every annotation decodes to the right
mask or the file is rejected with one line naming the annotation and the problem.

Handled: polygons (also several per instance), RLE with str or list counts, crowd
annotations (kept on base images, never pasted), category ids from 0 or sparse (remapped to
1..C, the original id kept as `source_id`), a missing `info`, images listed but absent on
disk (left out and reported). Rejected: annotations whose image_id is not listed, masks
whose RLE size differs from the image, annotations without a usable segmentation, images
whose size differs from the listed one or that cannot be decoded.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from pycocotools import mask as mask_util

from datagen.errors import InputError
from datagen.masks import CropMask


@dataclass
class Instance:
    ann_id: int
    category: int  # remapped id, 1..C
    mask: CropMask
    iscrowd: bool


@dataclass
class SourceImage:
    image_id: int
    path: Path
    width: int
    height: int
    instances: list[Instance] = field(default_factory=list)


@dataclass
class CocoSource:
    path: Path
    images_root: Path
    categories: list[dict]  # remapped: id 1..C, name, supercategory, source_id
    images: dict[int, SourceImage]  # present on disk, with at least one annotation (masks
    # decoded only for the images asked for)
    missing: list[str]  # file names listed but not found
    unannotated: int


def _decode(seg: object, h: int, w: int, where: str) -> np.ndarray:
    try:
        if isinstance(seg, list):
            polys = [p for p in seg if isinstance(p, list)]
            if not polys or any(len(p) < 6 or len(p) % 2 for p in polys):
                raise InputError("polygon with fewer than 3 points or an odd number of "
                                 "coordinates", where)
            rle = mask_util.merge(mask_util.frPyObjects(polys, h, w))
        elif isinstance(seg, dict) and "counts" in seg and "size" in seg:
            if [int(v) for v in seg["size"]] != [h, w]:
                raise InputError(f"RLE size {list(seg['size'])} differs from the image size "
                                 f"[{h}, {w}]", where)
            if isinstance(seg["counts"], list):
                if sum(seg["counts"]) != h * w:
                    raise InputError(f"RLE counts sum to {sum(seg['counts'])}, not H*W = "
                                     f"{h * w}", where)
                rle = mask_util.frPyObjects(seg, h, w)
            else:
                rle = {"size": [h, w], "counts": str(seg["counts"]).encode("ascii")}
        else:
            raise InputError("no usable segmentation (need polygons or RLE)", where)
        return mask_util.decode(rle).astype(bool)
    except InputError:
        raise
    except Exception as e:  # pycocotools raises bare exceptions on malformed input
        raise InputError(f"segmentation cannot be decoded ({e})", where) from None


def load_coco(path: Path, images_root: Path | None = None,
              decode: set[int] | None = None) -> CocoSource:
    """Check the whole file; decode masks of the images in `decode` (None: all)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError("COCO file not found", path) from None
    except json.JSONDecodeError as e:
        raise InputError(f"invalid JSON: {e}", path) from None
    if not isinstance(data, dict) or not isinstance(data.get("images"), list) or \
            not isinstance(data.get("annotations"), list):
        raise InputError("not a COCO instance file (needs 'images' and 'annotations' lists)",
                         path)
    root = Path(images_root) if images_root else path.parent
    cats_in = data.get("categories") or []
    try:
        src_ids = sorted({int(c["id"]) for c in cats_in})
    except (KeyError, TypeError, ValueError):
        raise InputError("every category needs an integer 'id'", path) from None
    remap = {sid: k + 1 for k, sid in enumerate(src_ids)}
    by_id = {int(c["id"]): c for c in cats_in}
    categories = [{"id": remap[sid], "name": str(by_id[sid].get("name", sid)),
                   "supercategory": str(by_id[sid].get("supercategory", "")),
                   "source_id": sid} for sid in src_ids]
    listed: dict[int, dict] = {}
    for im in data["images"]:
        try:
            listed[int(im["id"])] = im
        except (KeyError, TypeError, ValueError):
            raise InputError("every image needs an integer 'id'", path) from None
    images: dict[int, SourceImage] = {}
    missing = []
    for iid, im in listed.items():
        p = root / str(im.get("file_name", ""))
        if not p.is_file():
            missing.append(str(im.get("file_name")))
            continue
        try:
            images[iid] = SourceImage(iid, p, int(im["width"]), int(im["height"]))
        except (KeyError, TypeError, ValueError):
            raise InputError(f"image {iid}: needs width and height", path) from None
    annotated: set[int] = set()
    for a in data["annotations"]:
        where = f"{path}: annotation {a.get('id')}"
        try:
            iid, cat = int(a["image_id"]), int(a["category_id"])
        except (KeyError, TypeError, ValueError):
            raise InputError("needs integer image_id and category_id", where) from None
        if iid not in listed:
            raise InputError(f"image_id {iid} is not in 'images'", where)
        if cat not in remap:
            raise InputError(f"category_id {cat} is not in 'categories'", where)
        if iid not in images:
            continue  # its image is absent: reported with the missing images
        im = images[iid]
        annotated.add(iid)
        if decode is not None and iid not in decode:
            continue
        mask = CropMask.from_full(_decode(a.get("segmentation"), im.height, im.width, where))
        if mask.area == 0:
            continue  # empty masks carry no pixels to paste or to occlude
        im.instances.append(Instance(int(a.get("id", 0)), remap[cat], mask,
                                     bool(a.get("iscrowd", 0))))
    annotated_images = {k: v for k, v in images.items() if k in annotated}
    return CocoSource(path, root, categories, annotated_images, missing,
                      len(images) - len(annotated_images))


def read_image(im: SourceImage) -> np.ndarray:
    """BGR image, checked against the listed size."""
    img = cv2.imread(str(im.path), cv2.IMREAD_COLOR)
    if img is None:
        raise InputError("image cannot be decoded", im.path)
    if img.shape[:2] != (im.height, im.width):
        raise InputError(f"image is {img.shape[1]}x{img.shape[0]}, the COCO file says "
                         f"{im.width}x{im.height}", im.path)
    return img


def isolated(im: SourceImage, min_area: int, gap: int) -> list[Instance]:
    """Instances fit to paste: not crowd, at least `min_area` pixels, not touching the image
    border, and no other instance within `gap` pixels."""
    out = []
    kernel = np.ones((2 * gap + 1, 2 * gap + 1), np.uint8)
    for k, inst in enumerate(im.instances):
        m = inst.mask
        if inst.iscrowd or m.area < min_area:
            continue
        x0, y0, x1, y1 = m.box
        if x0 == 0 or y0 == 0 or x1 == im.width or y1 == im.height:
            continue
        grown_box = (x0 - gap, y0 - gap, x1 + gap, y1 + gap)
        grown = cv2.dilate(m.window(grown_box).astype(np.uint8), kernel) > 0
        if any((grown & o.mask.window(grown_box)).any()
               for j, o in enumerate(im.instances) if j != k):
            continue
        out.append(inst)
    return out
