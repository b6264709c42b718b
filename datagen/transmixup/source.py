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

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from datagen.errors import InputError
from datagen.io.images import read_image as decode_image
from datagen.io.readers import strict_int
from datagen.limits import check_image_size, check_name
from datagen.masks import CropMask, decode_segmentation, segmentation_problem
from datagen.paths import inside, read_json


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
    """The bool mask of a segmentation, checked before pycocotools sees it."""
    try:
        return decode_segmentation(seg, h, w)  # type: ignore[arg-type]
    except ValueError as e:
        raise InputError(str(e), where) from None


def _entries(data: dict, key: str, path: Path) -> list[dict]:
    items = data.get(key)
    if key == "categories" and items is None:
        return []
    if not isinstance(items, list):
        raise InputError(f"not a COCO instance file ('{key}' must be a list)", path)
    for k, x in enumerate(items):
        if not isinstance(x, dict):
            raise InputError(f"{key}[{k}] is not an object", path)
    return items


def _ids(items: list[dict], what: str, path: Path) -> list[int]:
    """The integer `id` of every entry, unique."""
    ids = [strict_int(x.get("id"), f"{what} id", path) for x in items]
    seen: set[int] = set()
    for i in ids:
        if i in seen:
            raise InputError(f"{what} id {i} is used twice", path)
        seen.add(i)
    return ids


def default_images_root(coco: Path) -> Path:
    """Where a COCO file's `file_name`s are relative to, when --images-root is not given:
    its folder; for a datagen output's `coco/<view>.json`, the output folder (or, for
    parts-from-poses, whose images are links, the source dataset they link to)."""
    coco = Path(coco)
    out = coco.parent.parent
    if coco.parent.name == "coco" and (out / "dataset.json").is_file():
        try:
            man = read_json(out / "dataset.json")
        except InputError:
            return out
        src = man.get("source_dataset_abs") if isinstance(man, dict) else None
        return Path(src) if isinstance(src, str) and Path(src).is_dir() else out
    return coco.parent


def load_coco(path: Path, images_root: Path | None = None,
              decode: set[int] | None = None) -> CocoSource:
    """Check the whole file; decode masks of the images in `decode` (None: all)."""
    path = Path(path)
    data = read_json(path, "COCO file")
    if not isinstance(data, dict):
        raise InputError("not a COCO instance file (needs 'images' and 'annotations' lists)",
                         path)
    images_in, anns_in = _entries(data, "images", path), _entries(data, "annotations", path)
    cats_in = _entries(data, "categories", path)
    root = Path(images_root) if images_root else default_images_root(path)
    src_ids = _ids(cats_in, "category", path)
    remap = {sid: k + 1 for k, sid in enumerate(sorted(src_ids))}
    by_id = dict(zip(src_ids, cats_in, strict=True))
    categories = [{"id": remap[sid],
                   "name": check_name(by_id[sid].get("name", str(sid)),
                                      f"category {sid} name", str(path)),
                   "supercategory": str(by_id[sid].get("supercategory", "")),
                   "source_id": sid} for sid in sorted(src_ids)]
    listed = dict(zip(_ids(images_in, "image", path), images_in, strict=True))
    images: dict[int, SourceImage] = {}
    missing = []
    for iid, im in listed.items():
        where = f"{path}: image {iid}"
        # inside the image root before anything is looked up: no absolute path, no '..'
        p = inside(root, im.get("file_name"), "file_name", where)  # type: ignore[arg-type]
        w, h = check_image_size(im.get("width"), im.get("height"), where)
        if not p.is_file():
            missing.append(str(im.get("file_name")))
            continue
        images[iid] = SourceImage(iid, p, w, h)
    _ids(anns_in, "annotation", path)
    annotated: set[int] = set()
    for a in anns_in:
        where = f"{path}: annotation {a.get('id')}"
        iid = strict_int(a.get("image_id"), "image_id", where)
        cat = strict_int(a.get("category_id"), "category_id", where)
        crowd = a.get("iscrowd", 0)
        if crowd not in (0, 1):  # also False / True
            raise InputError(f"iscrowd must be 0 or 1, got {crowd!r}", where)
        if iid not in listed:
            raise InputError(f"image_id {iid} is not in 'images'", where)
        if cat not in remap:
            raise InputError(f"category_id {cat} is not in 'categories'", where)
        if iid not in images:
            continue  # its image is absent: reported with the missing images
        src = images[iid]
        annotated.add(iid)
        if decode is not None and iid not in decode:
            problem = segmentation_problem(a.get("segmentation"), src.height, src.width)
            if problem is not None:
                raise InputError(problem, where)
            continue
        mask = CropMask.from_full(_decode(a.get("segmentation"), src.height, src.width, where))
        if mask.area == 0:
            continue  # empty masks carry no pixels to paste or to occlude
        src.instances.append(Instance(int(a["id"]), remap[cat], mask, bool(crowd)))
    annotated_images = {k: v for k, v in images.items() if k in annotated}
    return CocoSource(path, root, categories, annotated_images, missing,
                      len(images) - len(annotated_images))


def read_image(im: SourceImage) -> np.ndarray:
    """BGR image, checked against the listed size."""
    img = decode_image(im.path)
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
