"""`datagen validate`, the BOP side: every scene's files on their own, then the COCO views
against them (both are written from the same records, so any difference is damage)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from datagen.errors import InputError
from datagen.labels.records import bop_box
from datagen.limits import finite_number
from datagen.masks import tight_box
from datagen.paths import decimal, read_json
from datagen.validate.checks import Report, is_int, pose_ok

#: scene id -> {"dir", "camera", "gt", "info", "parts"} (the scene files as read)
Scenes = dict[int, dict]


def _read(path: Path, rep: Report, rel: Path) -> dict | None:
    if not path.exists():
        return None
    try:
        data = read_json(path)
    except InputError as e:
        rep.check(False, "bop", f"{rel}: {e.problem}")
        return None
    if not rep.check(isinstance(data, dict) and all(
            decimal(k) is not None for k in data), "bop",
            f"{rel}: not an object keyed by image ids"):
        return None
    return data  # type: ignore[return-value]


def _Rt(g: dict, where: str, rep: Report) -> np.ndarray | None:
    try:
        T = np.eye(4)
        T[:3, :3] = np.asarray(g["cam_R_m2c"], dtype=float).reshape(3, 3)
        T[:3, 3] = np.asarray(g["cam_t_m2c"], dtype=float).reshape(3) / 1000.0
    except (KeyError, ValueError, TypeError):
        rep.check(False, "bop", f"{where}: cam_R_m2c / cam_t_m2c are not 9 and 3 numbers")
        return None
    return T if pose_ok(T.tolist(), where, rep) else None


def _mask(path: Path, rep: Report, rel: str) -> np.ndarray | None:
    if not rep.check(path.exists(), "files", f"{rel}: missing {path.parent.name}/{path.name}"):
        return None
    m = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if m is None or m.ndim != 2:
        rep.check(False, "files", f"{rel}: {path.parent.name}/{path.name} unreadable")
        return None
    return np.asarray(m > 0)


def _frame_images(sd: Path, rel: Path, im: int, rep: Report) -> None:
    """A rendered frame has its RGB and a uint16 depth of the same size."""
    rgb = [p for p in (sd / "rgb").glob(f"{im:06d}.*")] if (sd / "rgb").is_dir() else []
    if not rgb:
        return
    d = sd / "depth" / f"{im:06d}.png"
    if not rep.check(d.exists(), "files", f"{rel}: missing depth/{d.name} (rgb/{rgb[0].name} "
                     "has one)"):
        return
    depth = cv2.imread(str(d), cv2.IMREAD_UNCHANGED)
    img = cv2.imread(str(rgb[0]), cv2.IMREAD_UNCHANGED)
    rep.check(depth is not None and depth.dtype == np.uint16 and depth.ndim == 2 and
              img is not None and depth.shape == img.shape[:2], "files",
              f"{rel}: depth/{d.name} is not a uint16 image of the RGB's size")


def _scene(sd: Path, root: Path, rep: Report) -> dict | None:
    rel = sd.relative_to(root)
    gt = _read(sd / "scene_gt.json", rep, rel / "scene_gt.json")
    cam = _read(sd / "scene_camera.json", rep, rel / "scene_camera.json")
    info = _read(sd / "scene_gt_info.json", rep, rel / "scene_gt_info.json")
    if gt is None or cam is None or info is None:
        rep.check(False, "bop", f"{rel}: scene_gt, scene_camera and scene_gt_info needed")
        return None
    rep.check(set(gt) == set(cam) == set(info), "bop", f"{rel}: image ids differ "
              "between scene_gt, scene_camera and scene_gt_info")
    for im, c in cam.items():
        K = c.get("cam_K") if isinstance(c, dict) else None
        ok = isinstance(K, list) and len(K) == 9 and all(finite_number(v) for v in K)
        rep.check(ok and K[0] > 0 and K[4] > 0, "bop",  # type: ignore[index]
                  f"{rel}/scene_camera.json im {im}: cam_K is not a camera matrix")
    for im, insts in gt.items():
        iid = int(im)
        _frame_images(sd, rel, iid, rep)
        infos = info.get(im)
        if not (isinstance(insts, list) and isinstance(infos, list) and
                len(infos) == len(insts)):
            rep.check(False, "bop",
                      f"{rel}: im {im}: scene_gt and scene_gt_info list different objects")
            continue
        for k, (g, gi) in enumerate(zip(insts, infos, strict=True)):
            where = f"{rel}/scene_gt.json im {im} gt {k}"
            if not rep.check(isinstance(g, dict) and is_int(g.get("obj_id")) and
                             isinstance(gi, dict), "bop", f"{where}: malformed entry"):
                continue
            _Rt(g, where, rep)
            visib = _mask(sd / "mask_visib" / f"{iid:06d}_{k:06d}.png", rep, str(rel))
            amodal = _mask(sd / "mask" / f"{iid:06d}_{k:06d}.png", rep, str(rel))
            if visib is not None:
                rep.check(int(visib.sum()) == gi.get("px_count_visib"), "bop",
                          f"{rel}: mask_visib/{iid:06d}_{k:06d}.png has {int(visib.sum())} px, "
                          f"scene_gt_info says {gi.get('px_count_visib')}")
                rep.check(bop_box(tight_box(visib)) == gi.get("bbox_visib"), "bop",
                          f"{rel}: im {im} gt {k}: bbox_visib {gi.get('bbox_visib')} is not "
                          f"the box of mask_visib {bop_box(tight_box(visib))} (BOP: "
                          "[x, y, x_max - x, y_max - y])")
            if visib is not None and amodal is not None and visib.shape == amodal.shape:
                rep.check(not (visib & ~amodal).any(), "bop",
                          f"{rel}: im {im} gt {k}: mask_visib is not inside mask (amodal)")
                _whole_silhouette(amodal, gi, f"{rel}: im {im} gt {k}", rep)
    return {"dir": sd, "camera": cam, "gt": gt, "info": info}


def _whole_silhouette(amodal: np.ndarray, gi: dict, where: str, rep: Report) -> None:
    """scene_gt_info counts the whole silhouette, beyond the image too (BOP's calc_gt_info):
    px_count_all >= the pixels of mask/, equal when bbox_obj lies inside the image, and
    bbox_obj holds the mask's box."""
    n, n_all, bb = int(amodal.sum()), gi.get("px_count_all"), gi.get("bbox_obj")
    if not rep.check(is_int(n_all) and n <= n_all, "bop",  # type: ignore[operator]
                     f"{where}: mask/ has {n} px, more than px_count_all {n_all}"):
        return
    valid = gi.get("px_count_valid")
    rep.check(is_int(valid) and 0 <= valid <= n, "bop",  # type: ignore[operator]
              f"{where}: px_count_valid {valid} is not within 0..{n} (the pixels of mask/)")
    if not (isinstance(bb, list) and len(bb) == 4 and all(is_int(v) for v in bb)):
        rep.check(False, "bop", f"{where}: bbox_obj {bb!r} is not 4 integers")
        return
    if bb == [-1, -1, -1, -1]:
        return
    h, w = amodal.shape
    x0, y0, x1, y1 = bb[0], bb[1], bb[0] + bb[2] + 1, bb[1] + bb[3] + 1
    if x0 >= 0 and y0 >= 0 and x1 <= w and y1 <= h:
        rep.check(n == n_all, "bop", f"{where}: bbox_obj {bb} is inside the image but "
                  f"px_count_all {n_all} is not the {n} px of mask/")
    box = tight_box(amodal)
    rep.check(box is None or (x0 <= box[0] and y0 <= box[1] and box[2] <= x1 and
                              box[3] <= y1), "bop",
              f"{where}: bbox_obj {bb} does not hold mask/'s box {bop_box(box)}")


def _parts_file(p: Path, root: Path, rep: Report) -> dict | None:
    rel = p.relative_to(root)
    gtp = _read(p, rep, rel)
    if gtp is None:
        return None
    for im, insts in gtp.items():
        if not rep.check(isinstance(insts, list), "bop", f"{rel}: im {im} is not a list"):
            continue
        for k, inst in enumerate(insts):
            if not rep.check(isinstance(inst, dict) and isinstance(inst.get("parts"), list),
                             "bop", f"{rel}: im {im} gt {k}: malformed entry"):
                continue
            for part in inst["parts"]:
                if rep.check(isinstance(part, dict), "bop", f"{rel}: im {im}: malformed part"):
                    _Rt(part, f"{rel} im {im} gt {k} part {part.get('part_id')}", rep)
    return gtp


def check_bop(root: Path, rep: Report) -> Scenes:
    """Every BOP scene of the folder; returns the scenes of the single split (for the
    cross-check with the COCO views) or {} when there are several splits."""
    scenes: dict[str, Scenes] = defaultdict(dict)
    for p in sorted(root.glob("*/*/scene_gt_parts.json")):
        gtp = _parts_file(p, root, rep)
        if gtp is not None and decimal(p.parent.name) is not None:
            scenes[p.parent.parent.name].setdefault(int(p.parent.name),
                                                    {"dir": p.parent})["parts"] = gtp
    for p in sorted(root.glob("*/*/scene_gt.json")):
        sd = p.parent
        s = _scene(sd, root, rep)
        if s is not None and decimal(sd.name) is not None:
            scenes[sd.parent.name].setdefault(int(sd.name), {}).update(s)
    if (root / "models").is_dir() or (root / "camera.json").exists():
        _dataset_files(root, scenes, rep)
    return next(iter(scenes.values())) if len(scenes) == 1 else {}


def _dataset_files(root: Path, scenes: dict[str, Scenes], rep: Report) -> None:
    """What bop_toolkit reads beside the scenes: camera.json, a model and a models_info
    entry for every obj_id of scene_gt.json, well-formed test targets."""
    cam = _json(root / "camera.json", rep)
    # the principal point may be 0 (a 1 px wide image) or outside the image (a crop)
    rep.check(isinstance(cam, dict) and all(finite_number(cam.get(k)) for k in ("cx", "cy"))
        and all(finite_number(cam.get(k)) and cam[k] > 0
        for k in ("fx", "fy", "width", "height", "depth_scale")), "bop",
        "camera.json: needs positive fx, fy, width, height and depth_scale, and finite cx, cy")
    info = _json(root / "models" / "models_info.json", rep)
    if not rep.check(isinstance(info, dict), "bop", "models/models_info.json missing"):
        return
    used = {g.get("obj_id") for split in scenes.values() for s in split.values()
            for insts in s.get("gt", {}).values() if isinstance(insts, list)
            for g in insts if isinstance(g, dict)}
    for obj_id in sorted(o for o in used if is_int(o)):
        e = info.get(str(obj_id))  # type: ignore[attr-defined]
        rep.check(isinstance(e, dict) and isinstance(e.get("diameter"), (int, float)) and
                  e["diameter"] > 0, "bop",
                  f"models/models_info.json: no entry with a diameter for obj_id {obj_id}")
        for folder in ("models", "models_eval"):
            rep.check((root / folder / f"obj_{obj_id:06d}.ply").exists(), "bop",
                      f"{folder}/obj_{obj_id:06d}.ply missing (scene_gt.json uses obj_id "
                      f"{obj_id})")
    targets = root / "test_targets_bop19.json"
    if targets.exists():
        t = _json(targets, rep)
        rep.check(isinstance(t, list) and all(
            isinstance(e, dict) and all(is_int(e.get(k)) for k in
                                        ("scene_id", "im_id", "obj_id", "inst_count"))
            for e in t), "bop", "test_targets_bop19.json: entries need integer scene_id, "
            "im_id, obj_id and inst_count")


def _json(path: Path, rep: Report) -> object:
    if not path.exists():
        return None
    try:
        return read_json(path)
    except InputError as e:
        rep.check(False, "bop", f"{path.name}: {e.problem}")
        return None


def _close(a: object, b: object, atol: float) -> bool:
    try:
        return bool(np.allclose(np.asarray(a, float), np.asarray(b, float), atol=atol))
    except (ValueError, TypeError):
        return False


def check_coco_against_bop(images: list[dict], objs: dict, parts: dict, scenes: Scenes,
                           rep: Report, obj_id: dict[int, int] | None = None) -> None:
    """The COCO images and annotations agree with the BOP files of their scene and image:
    the camera matrix, each object's obj_id (`obj_id` maps category ids to object ids) and
    pose, each part's pose."""
    obj_id = obj_id or {}
    by_key = {(im.get("scene_id"), im.get("im_id")): im for im in images}
    anns: dict[int, list[dict]] = defaultdict(list)
    for a in objs.values():
        anns[a["image_id"]].append(a)
    part_anns: dict[int, list[dict]] = defaultdict(list)
    for p in parts.values():
        part_anns[p.get("object_ann_id", -1)].append(p)
    for (sid, im_id), im in by_key.items():
        if not is_int(sid) or not is_int(im_id) or sid not in scenes:
            continue
        s = scenes[sid]
        key = str(im_id)
        if "camera" in s and key in s["camera"]:
            rep.check(_close(im.get("cam_K"), s["camera"][key].get("cam_K"), 1e-9), "bop",
                      f"coco image {im['id']} (scene {sid}, im {im_id}): cam_K differs from "
                      "scene_camera.json")
        gts = s.get("gt", {}).get(key, [])
        gtp = s.get("parts", {}).get(key, [])
        for a in anns[im["id"]]:
            k = a.get("gt_index")
            if not is_int(k):
                continue
            if "gt" in s and rep.check(0 <= k < len(gts), "bop",
                                       f"coco annotation {a['id']}: instance {k} not in "
                                       f"scene_gt.json (scene {sid}, im {im_id})"):
                g = gts[k]
                rep.check(g.get("obj_id") == obj_id.get(a["category_id"], a["category_id"]),
                          "categories",
                          f"coco annotation {a['id']}: category {a['category_id']} but "
                          f"scene_gt.json says obj_id {g.get('obj_id')} (scene {sid}, im "
                          f"{im_id}, gt {k})")
                T = np.asarray(a.get("T_cam_obj", np.eye(4)), float)
                rep.check(_close(T[:3, :3].reshape(9), g.get("cam_R_m2c"), 1e-9) and
                          _close(T[:3, 3] * 1000.0, g.get("cam_t_m2c"), 1e-6), "pose",
                          f"coco annotation {a['id']}: T_cam_obj differs from scene_gt.json "
                          f"(scene {sid}, im {im_id}, gt {k})")
            if 0 <= k < len(gtp) and isinstance(gtp[k], dict):
                by_part = {q.get("part_id"): q for q in gtp[k].get("parts", [])
                           if isinstance(q, dict)}
                for p in part_anns[a["id"]]:
                    q = by_part.get(p.get("part_id"))
                    T = np.asarray(p.get("T_cam_part", np.eye(4)), float)
                    rep.check(q is not None and
                              _close(T[:3, :3].reshape(9), q.get("cam_R_m2c"), 1e-9) and
                              _close(T[:3, 3] * 1000.0, q.get("cam_t_m2c"), 1e-6), "pose",
                              f"coco parts annotation {p['id']}: T_cam_part differs from "
                              f"scene_gt_parts.json (scene {sid}, im {im_id}, gt {k})")
