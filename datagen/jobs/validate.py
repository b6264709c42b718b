"""`datagen validate`: check every invariant of a dataset folder, list what fails.

What is checked (each a counted check; failures listed per kind, five at most):
- COCO files: structure and types, ids (>= 1, unique), every image file present, decodable
  (truncated files caught) and of the listed size, every segmentation well-formed for its
  image (checked before pycocotools sees it), `area` = the mask's pixels, `bbox` = the
  mask's tight box, poses rigid;
- between the three views: parts disjoint, their union the object mask, affordances the
  union of their parts, label images equal to the masks, categories consistent;
- BOP scenes (datagen.validate.bop): files, mask_visib inside mask, pixel counts, and
  that the COCO views and the BOP files tell the same story (cam_K, obj_id, poses, depth).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from datagen.errors import InputError
from datagen.io.images import read_image
from datagen.io.label_images import PART_LABEL_STRIDE
from datagen.io.outputs import check_image_entry
from datagen.masks import decode_segmentation, segmentation_problem, tight_box
from datagen.paths import read_json
from datagen.validate.bop import check_bop, check_coco_against_bop
from datagen.validate.checks import Report, is_int, is_number, pose_ok

VIEWS = ("objects", "parts", "affordances")
#: the largest id a COCO file may have: an int64, what pycocotools' arrays and torchvision's
#: tensors hold (1e20 was taken)
MAX_ID = 2**63 - 1


def _images(data: dict, f: str, root: Path, rep: Report) -> dict[int, dict]:
    images: dict[int, dict] = {}
    for im in data.get("images", []):
        if not rep.check(isinstance(im, dict) and is_int(im.get("id")) and
                         isinstance(im.get("file_name"), str) and is_int(im.get("width")) and
                         is_int(im.get("height")), "coco-structure",
                         f"{f}: image entry {str(im)[:80]} lacks an integer id, file_name, "
                         "width or height"):
            continue
        rep.check(1 <= im["id"] <= MAX_ID and im["id"] not in images, "ids",
                  f"{f}: image id {im['id']} < 1, over {MAX_ID} or duplicate")
        images[im["id"]] = im
        try:  # what show and report refuse: a file_name out of the folder, a broken cam_K
            check_image_entry(im, f"{f}: image {im['id']}")
        except InputError as e:
            rep.check(False, "coco-structure", e.line())
            continue  # (its file is not looked at: /etc/passwd was opened)
        p = root / im["file_name"]
        if not rep.check(p.is_file(), "files",
                         f"{f}: image {im['id']} file missing: {im['file_name']}"):
            continue
        try:
            img = read_image(p, "image", cv2.IMREAD_UNCHANGED)
        except InputError as e:
            rep.check(False, "files", f"{f}: {im['file_name']}: {e.problem}")
            continue
        rep.check(img.shape[:2] == (im["height"], im["width"]), "files",
                  f"{f}: {im['file_name']} is {img.shape[1]}x{img.shape[0]}, listed as "
                  f"{im['width']}x{im['height']}")
    return images


def _annotation(a: object, f: str, images: dict, cats: set, rep: Report,
                ids: set) -> dict | None:
    """One annotation checked; with its decoded mask under "_mask", or None if unusable."""
    if not rep.check(isinstance(a, dict), "coco-structure", f"{f}: annotation is not an object"):
        return None
    assert isinstance(a, dict)
    where = f"{f} annotation {a.get('id')}"
    for key in ("id", "image_id", "category_id"):
        if not rep.check(is_int(a.get(key)), "coco-structure",
                         f"{where}: {key} must be an integer"):
            return None
    rep.check(1 <= a["id"] <= MAX_ID and a["id"] not in ids, "ids",
              f"{where}: id < 1, over {MAX_ID} or duplicate")
    ids.add(a["id"])
    rep.check(a["category_id"] in cats, "ids", f"{where}: unknown category {a['category_id']}")
    im = images.get(a["image_id"])
    if not rep.check(im is not None, "ids", f"{where}: unknown image_id {a['image_id']}"):
        return None
    assert im is not None
    seg = a.get("segmentation")
    problem = segmentation_problem(seg, im["height"], im["width"])
    if not rep.check(problem is None, "masks", f"{where}: {problem}"):
        return None
    if isinstance(seg, dict):
        rep.check(isinstance(seg["counts"], str), "masks", f"{where}: RLE counts not str")
    m = decode_segmentation(seg, im["height"], im["width"])  # type: ignore[arg-type]
    if not rep.check(m.any(), "masks", f"{where}: empty mask"):
        return None
    area, bbox = a.get("area"), a.get("bbox")
    if isinstance(seg, dict):
        rep.check(area == int(m.sum()), "area",
                  f"{where}: area {area} != mask pixel count {int(m.sum())}")
    box = tight_box(m)
    assert box is not None
    tight = [box[0], box[1], box[2] - box[0], box[3] - box[1]]
    ok = isinstance(bbox, list) and len(bbox) == 4 and all(is_number(v) for v in bbox)
    if ok and isinstance(seg, dict):
        ok = bool(np.allclose(np.asarray(bbox, float), tight, atol=1e-6))
    elif ok:  # polygons (outer contours) rasterize inside the pixel mask whose box is
        # written, thin pieces losing a few pixels: the box holds them, and not much more
        x, y, w, h = (float(v) for v in bbox)  # type: ignore[union-attr]
        t0, t1 = np.asarray(tight[:2], float), np.asarray(tight[:2], float) + tight[2:]
        b0, b1 = np.array([x, y]), np.array([x + w, y + h])
        slack = np.maximum(4.0, 0.25 * (t1 - t0))
        ok = bool((b0 <= t0 + 1e-6).all() and (b1 >= t1 - 1e-6).all() and
                  (t0 - b0 <= slack).all() and (b1 - t1 <= slack).all())
    rep.check(ok, "bbox", f"{where}: bbox {bbox} is not the mask's box {tight}")
    for key in ("T_cam_obj", "T_cam_part"):
        if key in a:
            pose_ok(a[key], where, rep)
    return {**a, "_mask": m}


def check_coco(root: Path, view: str, data: object, rep: Report,
               image_root: Path) -> tuple[dict[int, dict], list[dict], dict[int, dict]]:
    """(annotations by id with their masks, images, categories by id) of one view."""
    f = f"coco/{view}.json"
    if not rep.check(isinstance(data, dict), "coco-structure",
                     f"{f}: not a COCO object (a JSON object with images, annotations, ...)"):
        return {}, [], {}
    assert isinstance(data, dict)
    for key in ("info", "licenses", "images", "annotations", "categories"):
        rep.check(key in data, "coco-structure", f"{f}: missing key {key!r}")
    for key in ("images", "annotations", "categories"):
        if not rep.check(isinstance(data.get(key, []), list), "coco-structure",
                         f"{f}: {key!r} is not a list"):
            return {}, [], {}
    cats = {c["id"]: c for c in data.get("categories", [])
            if isinstance(c, dict) and is_int(c.get("id"))}
    rep.check(len(cats) == len(data.get("categories", [])), "coco-structure",
              f"{f}: a category without an integer id")
    rep.check(all(1 <= c <= MAX_ID for c in cats), "ids", f"{f}: category id < 1 or over "
              f"{MAX_ID}")
    images = _images(data, f, image_root, rep)
    anns: dict[int, dict] = {}
    ids: set[int] = set()
    for a in data.get("annotations", []):
        checked = _annotation(a, f, images, set(cats), rep, ids)
        if checked is not None:
            anns[checked["id"]] = checked
    return anns, list(images.values()), cats


def object_ids(categories: dict[int, dict]) -> dict[int, int]:
    """objects.json category id -> the spec's object id (`object_id`; the same number
    unless the output was made with --contiguous-ids)."""
    return {cid: c.get("object_id", cid) for cid, c in categories.items()}


def check_views(objs: dict, parts: dict, affs: dict, cats: dict[str, dict],
                rep: Report) -> None:
    """Parts partition their object; affordances are unions of parts; categories agree."""
    by_obj: dict[int, list[dict]] = defaultdict(list)
    obj_id = object_ids(cats["objects"])
    for p in parts.values():
        by_obj[p.get("object_ann_id", -1)].append(p)
        c = cats["parts"].get(p["category_id"], {})
        o = objs.get(p.get("object_ann_id", -1))
        if o is not None and c:
            rep.check(c.get("object_id") == obj_id.get(o["category_id"]) and
                      c.get("part_id") == p.get("part_id") and
                      c.get("affordance_id") == p.get("affordance_id"), "categories",
                      f"parts.json annotation {p['id']}: category {p['category_id']} is not "
                      f"part {p.get('part_id')} of object category {o['category_id']}")
    for oid, plist in by_obj.items():
        o = objs.get(oid)
        if not rep.check(o is not None, "parts",
                         f"part annotations reference missing object {oid}"):
            continue
        assert o is not None
        if not isinstance(o["segmentation"], dict):
            # polygons are approximations of the pixel masks: only a loose agreement holds
            union = np.logical_or.reduce([p["_mask"] for p in plist])
            iou = (union & o["_mask"]).sum() / max((union | o["_mask"]).sum(), 1)
            rep.check(iou >= 0.8, "parts", f"object {oid}: polygon parts cover the object "
                      f"polygon poorly (IoU {iou:.2f})")
            continue
        union = np.zeros_like(o["_mask"])
        for p in plist:
            m = p["_mask"]
            if m.shape != union.shape:
                continue
            rep.check(not (m & ~o["_mask"]).any(), "parts",
                      f"parts.json annotation {p['id']}: part mask not inside object {oid}")
            rep.check(not (m & union).any(), "parts",
                      f"parts.json annotation {p['id']}: overlaps another part of object {oid}")
            union |= m
        rep.check(bool((union == o["_mask"]).all()), "parts",
                  f"object {oid}: union of part masks != object mask")
    for a in affs.values():
        rep.check(a["category_id"] == a.get("affordance_id"), "categories",
                  f"affordances.json annotation {a['id']}: category {a['category_id']} != "
                  f"affordance_id {a.get('affordance_id')}")
        if not isinstance(a["segmentation"], dict):
            continue
        plist = [p for p in by_obj.get(a.get("object_ann_id", -1), [])
                 if p.get("affordance_id") == a.get("affordance_id")]
        union = np.zeros_like(a["_mask"])
        for p in plist:
            if p["_mask"].shape == union.shape:
                union |= p["_mask"]
        rep.check(bool((union == a["_mask"]).all()), "affordances",
                  f"affordances.json annotation {a['id']}: != union of its parts")


def check_label_images(root: Path, images: list[dict], parts: dict, affs: dict,
                       rep: Report) -> None:
    """Each image's part_label / affordance_label PNG equals what its COCO masks say."""
    by_image: dict[int, list[dict]] = defaultdict(list)
    for p in parts.values():
        by_image[p["image_id"]].append(p)
    affs_by_image: dict[int, list[dict]] = defaultdict(list)
    for a in affs.values():
        affs_by_image[a["image_id"]].append(a)
    for im in images:
        for role, anns, value in (
                ("part_label", by_image[im["id"]],
                 lambda a: PART_LABEL_STRIDE * (a.get("gt_index", 0) + 1) + a["part_id"]),
                ("affordance_label", affs_by_image[im["id"]], lambda a: a["affordance_id"])):
            rel = im.get(f"{role}_file")
            if not isinstance(rel, str) or any(not isinstance(a["segmentation"], dict)
                                               for a in anns):
                continue
            img = cv2.imread(str(root / rel), cv2.IMREAD_UNCHANGED)
            if img is None:
                rep.check(False, "files", f"{rel}: missing or unreadable")
                continue
            expected = np.zeros((im["height"], im["width"]), np.int64)
            for a in anns:
                if a["_mask"].shape == expected.shape:
                    expected[a["_mask"]] = value(a)
            same = img.shape == expected.shape and bool(np.array_equal(img, expected))
            rep.check(same, "labels",
                      f"{rel}: pixels disagree with coco/{role.split('_')[0]}s.json "
                      f"(image {im['id']})")


def _manifest(root: Path, rep: Report) -> dict:
    p = root / "dataset.json"
    if not p.exists():
        return {}
    try:
        m = read_json(p)
    except InputError as e:
        rep.check(False, "manifest", f"dataset.json: {e.problem}")
        return {}
    if not isinstance(m, dict):
        rep.check(False, "manifest", "dataset.json: not an object")
        return {}
    return m


def validate(root: Path) -> Report:
    """Check a dataset folder (COCO views under coco/, BOP scenes under <split>/<scene>/)."""
    root = Path(root)
    if not root.is_dir():
        raise InputError("dataset folder not found", root)
    views = {v: root / "coco" / f"{v}.json" for v in VIEWS
             if (root / "coco" / f"{v}.json").exists()}
    scenes = list(root.glob("*/*/scene_gt.json")) + list(root.glob("*/*/scene_gt_parts.json"))
    if not views and not scenes:
        if (root / ".done").is_dir():  # (the COCO files are written once every item is)
            raise InputError("an unfinished run (no COCO files or BOP scenes yet): run its "
                             "command again with --resume to finish it, then validate", root)
        raise InputError("no coco/*.json and no BOP scenes (<split>/<scene>/scene_gt.json) "
                         "found: not a datagen output folder", root)
    rep = Report()
    manifest = _manifest(root, rep)
    if views or (root / ".done").is_dir():  # every run of datagen's writes its manifest
        rep.check((root / "dataset.json").is_file(), "manifest", "dataset.json missing")
    listed = manifest.get("files", {}).get("coco", []) if isinstance(
        manifest.get("files"), dict) else []
    for rel in listed if isinstance(listed, list) else []:
        rep.check(isinstance(rel, str) and (root / rel).is_file(), "files",
                  f"{rel}: listed in dataset.json, missing")
    images_at = root  # every file_name resolves from the output folder (links included)
    loaded, cats = {}, {}
    images: list[dict] = []
    for v, p in views.items():
        try:
            data = read_json(p)
        except InputError as e:
            rep.check(False, "coco-structure", f"coco/{v}.json: {e.problem}")
            continue
        loaded[v], ims, cats[v] = check_coco(root, v, data, rep, images_at)
        images = ims or images
    if {"objects", "parts", "affordances"} <= set(loaded):
        check_views(loaded["objects"], loaded["parts"], loaded["affordances"], cats, rep)
        check_label_images(root, images, loaded["parts"], loaded["affordances"], rep)
    bop = check_bop(root, rep)
    if "objects" in loaded and bop:
        check_coco_against_bop(images, loaded["objects"], loaded.get("parts", {}), bop, rep,
                               object_ids(cats["objects"]))
    return rep
