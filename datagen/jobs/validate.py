"""`datagen validate`: check every invariant of a dataset folder, list what fails."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from datagen.errors import InputError
from datagen.geometry.se3 import check_pose
from datagen.io.images import image_size
from datagen.io.label_images import PART_LABEL_STRIDE
from datagen.masks import decode_segmentation

VIEWS = ("objects", "parts", "affordances")


class Report:
    def __init__(self, limit_per_kind: int = 5) -> None:
        self.failures: list[str] = []
        self.checked = 0
        self._per_kind: dict[str, int] = defaultdict(int)
        self.limit = limit_per_kind

    def check(self, ok: bool, kind: str, msg: str) -> None:
        self.checked += 1
        if not ok:
            self._per_kind[kind] += 1
            if self._per_kind[kind] <= self.limit:
                self.failures.append(f"{kind}: {msg}")

    def summary(self) -> list[str]:
        extra = [f"{k}: {n - self.limit} more failures not listed"
                 for k, n in self._per_kind.items() if n > self.limit]
        return self.failures + extra


def _pose(T: list, where: str, rep: Report) -> None:
    problem = check_pose(np.asarray(T, dtype=float))
    rep.check(problem is None, "pose", f"{where}: {problem}")


def _check_coco(root: Path, view: str, data: dict, rep: Report,
                image_root: Path | None = None) -> dict[int, dict]:
    f = f"coco/{view}.json"
    for key in ("info", "licenses", "images", "annotations", "categories"):
        rep.check(key in data, "coco-structure", f"{f}: missing key {key!r}")
    images = {im["id"]: im for im in data.get("images", [])}
    rep.check(len(images) == len(data.get("images", [])), "ids", f"{f}: duplicate image ids")
    rep.check(all(i >= 1 for i in images), "ids", f"{f}: image id < 1")
    cats = {c["id"] for c in data.get("categories", [])}
    rep.check(all(c >= 1 for c in cats), "ids", f"{f}: category id < 1")
    for im in images.values():
        p = (image_root or root) / im["file_name"]
        if not p.exists():
            rep.check(False, "files", f"{f}: image {im['id']} file missing: {im['file_name']}")
            continue
        size = image_size(p)
        rep.check(size == (im["width"], im["height"]), "files",
                  f"{f}: {im['file_name']} is {size}, listed as {(im['width'], im['height'])}")
    ann_ids: set[int] = set()
    anns = {}
    for a in data.get("annotations", []):
        where = f"{f} annotation {a.get('id')}"
        rep.check(a["id"] >= 1 and a["id"] not in ann_ids, "ids", f"{where}: id < 1 or duplicate")
        ann_ids.add(a["id"])
        rep.check(a["category_id"] in cats, "ids", f"{where}: unknown category {a['category_id']}")
        im = images.get(a["image_id"])
        if im is None:
            rep.check(False, "ids", f"{where}: unknown image_id {a['image_id']}")
            continue
        seg = a["segmentation"]
        if isinstance(seg, dict):
            rep.check(list(seg["size"]) == [im["height"], im["width"]], "masks",
                      f"{where}: mask size {seg['size']} != image size")
            rep.check(isinstance(seg["counts"], str), "masks", f"{where}: RLE counts not str")
        else:
            rep.check(all(len(p) >= 6 and len(p) % 2 == 0 for p in seg), "masks",
                      f"{where}: polygon with < 3 points")
        m = decode_segmentation(seg, im["height"], im["width"])
        if isinstance(seg, dict):
            rep.check(int(m.sum()) == a["area"], "area",
                      f"{where}: area {a['area']} != mask pixel count {int(m.sum())}")
        ys, xs = np.nonzero(m)
        if len(xs):
            x, y, w, h = a["bbox"]
            inside = x <= xs.min() + 1e-6 and y <= ys.min() + 1e-6 and \
                xs.max() + 1 <= x + w + 1e-6 and ys.max() + 1 <= y + h + 1e-6
            rep.check(inside, "bbox", f"{where}: bbox {a['bbox']} does not enclose the mask")
        else:
            rep.check(False, "masks", f"{where}: empty mask")
        for key in ("T_cam_obj", "T_cam_part"):
            if key in a:
                _pose(a[key], where, rep)
        anns[a["id"]] = {**a, "_mask": m}
    return anns


def _check_parts_vs_objects(objs: dict, parts: dict, affs: dict, rep: Report) -> None:
    by_obj: dict[int, list[dict]] = defaultdict(list)
    for p in parts.values():
        by_obj[p["object_ann_id"]].append(p)
    for oid, plist in by_obj.items():
        o = objs.get(oid)
        if o is None:
            rep.check(False, "parts", f"part annotations reference missing object {oid}")
            continue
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
            rep.check(not (m & ~o["_mask"]).any(), "parts",
                      f"parts.json annotation {p['id']}: part mask not inside object {oid}")
            rep.check(not (m & union).any(), "parts",
                      f"parts.json annotation {p['id']}: overlaps another part of object {oid}")
            union |= m
        rep.check(bool((union == o["_mask"]).all()), "parts",
                  f"object {oid}: union of part masks != object mask")
    for a in affs.values():
        if not isinstance(a["segmentation"], dict):
            continue
        plist = [p for p in by_obj.get(a["object_ann_id"], [])
                 if p["affordance_id"] == a["affordance_id"]]
        union = np.zeros_like(a["_mask"])
        for p in plist:
            union |= p["_mask"]
        rep.check(bool((union == a["_mask"]).all()), "affordances",
                  f"affordances.json annotation {a['id']}: != union of its parts")


def _check_bop(root: Path, rep: Report) -> int:
    for p in sorted(root.glob("*/*/scene_gt_parts.json")):
        rel = p.relative_to(root)
        try:
            gtp = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError) as e:
            rep.check(False, "bop", f"{rel}: {e}")
            continue
        for im, insts in gtp.items():
            for k, inst in enumerate(insts):
                for part in inst["parts"]:
                    T = np.eye(4)
                    T[:3, :3] = np.asarray(part["cam_R_m2c"]).reshape(3, 3)
                    T[:3, 3] = np.asarray(part["cam_t_m2c"]) / 1000.0
                    _pose(T.tolist(), f"{rel} im {im} gt {k} part {part['part_id']}", rep)
    scenes = sorted(p.parent for p in root.glob("*/*/scene_gt.json"))
    for sd in scenes:
        rel = sd.relative_to(root)
        try:
            gt = json.loads((sd / "scene_gt.json").read_text())
            cam = json.loads((sd / "scene_camera.json").read_text())
            info = json.loads((sd / "scene_gt_info.json").read_text())
        except (OSError, json.JSONDecodeError) as e:
            rep.check(False, "bop", f"{rel}: {e}")
            continue
        rep.check(set(gt) == set(cam) == set(info), "bop", f"{rel}: image ids differ "
                  "between scene_gt, scene_camera and scene_gt_info")
        for im, insts in gt.items():
            for k, g in enumerate(insts):
                T = np.eye(4)
                T[:3, :3] = np.asarray(g["cam_R_m2c"]).reshape(3, 3)
                T[:3, 3] = np.asarray(g["cam_t_m2c"]) / 1000.0
                _pose(T.tolist(), f"{rel}/scene_gt.json im {im} gt {k}", rep)
                for sub in ("mask", "mask_visib"):
                    p = sd / sub / f"{int(im):06d}_{k:06d}.png"
                    if not p.exists():
                        rep.check(False, "files", f"{rel}: missing {sub}/{p.name}")
                        continue
                    if sub == "mask_visib" and im in info and k < len(info[im]):
                        m = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
                        n = int((m > 0).sum()) if m is not None else -1
                        rep.check(n == info[im][k]["px_count_visib"], "bop",
                                  f"{rel}: {sub}/{p.name} has {n} px, scene_gt_info says "
                                  f"{info[im][k]['px_count_visib']}")
    return len(scenes)


def _check_label_images(root: Path, images: list[dict], parts: dict, affs: dict,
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
                 lambda a: PART_LABEL_STRIDE * (a["instance_id"] + 1) + a["part_id"]),
                ("affordance_label", affs_by_image[im["id"]], lambda a: a["affordance_id"])):
            rel = im.get(f"{role}_file")
            if rel is None or any(not isinstance(a["segmentation"], dict) for a in anns):
                continue
            img = cv2.imread(str(root / rel), cv2.IMREAD_UNCHANGED)
            if img is None:
                rep.check(False, "files", f"{rel}: missing or unreadable")
                continue
            expected = np.zeros((im["height"], im["width"]), np.int64)
            for a in anns:
                expected[a["_mask"]] = value(a)
            rep.check(img.shape == expected.shape and bool((img == expected).all()), "labels",
                      f"{rel}: pixels disagree with coco/{role.split('_')[0]}s.json "
                      f"(image {im['id']})")


def image_root_of(root: Path, rep: Report) -> Path:
    """Where COCO file_names point: dataset.json's image_root (relative, then absolute)."""
    manifest = root / "dataset.json"
    if not manifest.exists():
        return root
    try:
        m = json.loads(manifest.read_text())
    except json.JSONDecodeError as e:
        rep.check(False, "manifest", f"dataset.json: invalid JSON ({e})")
        return root
    if "image_root" not in m:
        return root
    for cand in (root / m["image_root"], Path(m.get("image_root_abs", ""))):
        if cand.is_dir():
            return cand
    rep.check(False, "files", f"dataset.json: image root {m['image_root']} (or "
              f"{m.get('image_root_abs')}) not found")
    return root


def validate(root: Path) -> Report:
    """Check a dataset folder (COCO views under coco/, BOP scenes under <split>/<scene>/)."""
    root = Path(root)
    if not root.is_dir():
        raise InputError("dataset folder not found", root)
    views = {v: root / "coco" / f"{v}.json" for v in VIEWS
             if (root / "coco" / f"{v}.json").exists()}
    scenes = list(root.glob("*/*/scene_gt.json")) + list(root.glob("*/*/scene_gt_parts.json"))
    if not views and not scenes:
        raise InputError("no coco/*.json and no BOP scenes (<split>/<scene>/scene_gt.json) "
                         "found: not a datagen output folder", root)
    rep = Report()
    images_at = image_root_of(root, rep)
    loaded = {}
    images: list[dict] = []
    for v, p in views.items():
        try:
            data = json.loads(p.read_text())
        except json.JSONDecodeError as e:
            rep.check(False, "coco-structure", f"coco/{v}.json: invalid JSON ({e})")
            continue
        loaded[v] = _check_coco(root, v, data, rep, images_at)
        images = data.get("images", images)
    if {"objects", "parts", "affordances"} <= set(loaded):
        _check_parts_vs_objects(loaded["objects"], loaded["parts"], loaded["affordances"], rep)
        _check_label_images(root, images, loaded["parts"], loaded["affordances"], rep)
    _check_bop(root, rep)
    return rep
