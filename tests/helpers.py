"""Helpers shared by the end-to-end tests."""

from __future__ import annotations

import contextlib
import hashlib
import io
from pathlib import Path

from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval


def tree_digest(root: Path) -> dict[str, str]:
    """sha256 of every dataset file (the done records excluded)."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_file() and not rel.startswith(".done"):
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def gt_as_detections_ap(coco_json: Path) -> float:
    """COCOeval segm AP with the ground truth scored as detections (1.0 when consistent)."""
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO(str(coco_json))
        dets = [{"image_id": a["image_id"], "category_id": a["category_id"],
                 "segmentation": a["segmentation"], "score": 1.0, "bbox": a["bbox"]}
                for a in gt.dataset["annotations"]]
        ev = COCOeval(gt, gt.loadRes(dets), "segm")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return float(ev.stats[0])
