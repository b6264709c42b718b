"""`datagen eval masks GT PRED`: semantic scores (weighted F-measure, IoU per class, mIoU,
pixel accuracy) and instance scores (COCO AP via pycocotools, Hungarian instance mIoU) of
predicted masks against one COCO view of ours (objects, parts or affordances).

PRED is a COCO results list (`[{image_id, category_id, segmentation (RLE or polygons),
score}]`, what detectron2 / mmdetection write) or a folder of label PNGs, one per image at
the image's `file_name` with a .png suffix, each pixel the category id (0 = none); a label
folder gets the semantic scores only.
"""

from __future__ import annotations

import contextlib
import io
from collections import defaultdict
from pathlib import Path

import numpy as np

from datagen.errors import InputError
from datagen.eval.masks import confusion, instance_ious, weighted_fmeasure
from datagen.limits import check_image_size
from datagen.masks import decode_or_refuse, segmentation_problem
from datagen.paths import read_json, relative_path


def _is_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _coco_path(gt: Path, view: str) -> Path:
    gt = Path(gt)
    if gt.is_dir():
        p = gt / "coco" / f"{view}.json"
        if not p.is_file():
            raise InputError(f"no coco/{view}.json in the ground truth folder", gt)
        return p
    if not gt.is_file():
        raise InputError("ground truth not found", gt)
    return gt


def evaluate_masks(gt: Path, pred: Path, view: str = "objects",
                   score_threshold: float = 0.5) -> dict:
    from pycocotools.cocoeval import COCOeval

    from datagen.io.coco import coco_api, read_coco

    gt_path = _coco_path(gt, view)
    coco = coco_api(read_coco(gt_path, "ground truth"))
    cats = sorted(coco.getCatIds())
    if not cats:
        raise InputError("the ground truth has no categories", gt_path)
    slot = {c: k + 1 for k, c in enumerate(cats)}
    names = {c: coco.cats[c]["name"] for c in cats}
    n = len(cats) + 1
    pred = Path(pred)
    results: list[dict] | None = None
    if pred.is_dir():
        label_dir = pred
    else:
        data = read_json(pred, "predictions")
        if not isinstance(data, list):
            raise InputError("expected a COCO results list (or a folder of label PNGs)", pred)
        results = data
        label_dir = None
    by_image: dict[int, list[dict]] = defaultdict(list)
    for k, r in enumerate(results or []):
        if not isinstance(r, dict) or not {"image_id", "category_id", "segmentation"} <= set(r):
            raise InputError(f"result {k}: needs image_id, category_id and segmentation", pred)
        if not _is_int(r["image_id"]) or r["image_id"] not in coco.imgs:
            raise InputError(f"result {k}: image_id {r['image_id']!r} is not an image of the "
                             "ground truth", pred)
        if not _is_int(r["category_id"]) or r["category_id"] not in slot:
            raise InputError(f"result {k}: category_id {r['category_id']} is not a category of "
                             f"{gt_path.name}", pred)
        im = coco.imgs[r["image_id"]]
        problem = segmentation_problem(r["segmentation"], int(im["height"]), int(im["width"]))
        if problem is not None:  # every result reaches COCOeval, whatever its score
            raise InputError(f"result {k}: {problem}", pred)
        score = r.get("score", 1.0)
        if isinstance(score, bool) or not isinstance(score, (int, float)) or \
                not np.isfinite(score):
            raise InputError(f"result {k}: 'score' must be a finite number", pred)
        by_image[int(r["image_id"])].append(r)

    conf = np.zeros((n, n), np.int64)
    wfb: dict[int, list[float]] = defaultdict(list)
    inst: list[float] = []
    for img_id in sorted(coco.imgs):
        im = coco.imgs[img_id]
        w, h = check_image_size(im.get("width"), im.get("height"), str(gt_path),
                                f"image {img_id}")
        gt_map = np.zeros((h, w), np.int32)
        gt_inst: dict[int, list[np.ndarray]] = defaultdict(list)
        for a in coco.loadAnns(coco.getAnnIds(imgIds=[img_id], iscrowd=None)):
            m = decode_or_refuse(a["segmentation"], h, w, f"{gt_path}: annotation {a['id']}")
            gt_map[m] = slot[a["category_id"]]
            gt_inst[a["category_id"]].append(m)
        pr_map = np.zeros((h, w), np.int32)
        pr_inst: dict[int, list[np.ndarray]] = defaultdict(list)
        if label_dir is not None:
            rel = relative_path(im.get("file_name"), f"image {img_id}: file_name", gt_path)
            pr_map = _label_png(label_dir / rel.with_suffix(".png"), h, w, slot)
        else:
            kept = [r for r in by_image.get(img_id, [])
                    if float(r.get("score", 1.0)) >= score_threshold]
            for k, r in enumerate(sorted(kept, key=lambda r: float(r.get("score", 1.0)))):
                m = decode_or_refuse(r["segmentation"], h, w,
                                     f"{pred}: image {img_id} result {k}")
                pr_map[m] = slot[r["category_id"]]  # higher scores painted last, on top
                pr_inst[r["category_id"]].append(m)
        conf += confusion(gt_map, pr_map, n)
        for c in cats:
            g = gt_map == slot[c]
            if g.any():
                wfb[c].append(weighted_fmeasure((pr_map == slot[c]).astype(float), g))
        if label_dir is None:
            for c, masks in gt_inst.items():
                inst += instance_ious(masks, pr_inst.get(c, []))

    tp = np.diag(conf).astype(float)
    union = conf.sum(0) + conf.sum(1) - np.diag(conf)
    present = [c for c in cats if conf[slot[c]].sum() > 0]
    per_class = {}
    for c in cats:
        k = slot[c]
        per_class[names[c]] = {
            "images": len(wfb[c]),
            "wfb": round(float(np.mean(wfb[c])), 4) if wfb[c] else None,
            "iou": round(float(tp[k] / union[k]), 4) if union[k] else None}
    semantic = {
        "per_class": per_class,
        "mean_wfb": _mean([per_class[names[c]]["wfb"] for c in present]),
        "miou": _mean([per_class[names[c]]["iou"] for c in present]),
        "pixel_accuracy": round(float(tp.sum() / max(conf.sum(), 1)), 4)}
    report: dict = {"view": view, "images": len(coco.imgs), "semantic": semantic}
    if results is not None:
        ap = [0.0] * 12
        if results:
            with contextlib.redirect_stdout(io.StringIO()):
                # scored on the segmentation: a bbox on some results only (or a broken
                # one) would send loadRes down its box path
                # (a result without a score is scored 1.0, as in the semantic maps;
                # pycocotools needs the key)
                dt = coco.loadRes([{"score": 1.0, **{k: v for k, v in r.items() if k != "bbox"}}
                                   for r in results])
                ev = COCOeval(coco, dt, "segm")
                ev.evaluate()
                ev.accumulate()
                ev.summarize()
            ap = [float(v) for v in ev.stats]
        report["instance"] = {"ap": round(ap[0], 4), "ap50": round(ap[1], 4),
                              "ap75": round(ap[2], 4), "instances": len(inst),
                              "miou": round(float(np.mean(inst)), 4) if inst else None,
                              "score_threshold": score_threshold}
    return {"masks": report}


def _mean(vals: list[float | None]) -> float | None:
    v = [x for x in vals if x is not None]
    return round(float(np.mean(v)), 4) if v else None


def _label_png(path: Path, h: int, w: int, slot: dict[int, int]) -> np.ndarray:
    from datagen.io.readers import read_png

    img = read_png(path, "predicted label", (h, w)).astype(np.int64)
    out = np.zeros((h, w), np.int32)
    for c, k in slot.items():
        out[img == c] = k
    bad = np.setdiff1d(np.unique(img), [0, *slot])
    if bad.size:
        raise InputError(f"holds values {bad[:5].tolist()} that are no category id", path)
    return out


def print_masks(masks: dict, console) -> None:  # noqa: ANN001 - rich Console
    sem = masks["semantic"]
    console.print(f"| {masks['view']} class | images | F_w | IoU |")
    console.print("|---|---|---|---|")
    for name, r in sem["per_class"].items():
        def f(v: float | None) -> str:
            return "-" if v is None else f"{v:.4f}"
        console.print(f"| {name} | {r['images']} | {f(r['wfb'])} | {f(r['iou'])} |")
    console.print(f"| **mean** |  | {sem['mean_wfb']} | {sem['miou']} |")
    console.print(f"\npixel accuracy {sem['pixel_accuracy']}")
    if "instance" in masks:
        i = masks["instance"]
        console.print(f"instances: AP {i['ap']:.4f}, AP50 {i['ap50']:.4f}, AP75 {i['ap75']:.4f}, "
                      f"instance mIoU {i['miou']} over {i['instances']} true instances")
