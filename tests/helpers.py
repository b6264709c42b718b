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


def assert_resume_after_sigkill_matches(args: list[str], out: Path, after: int = 3) -> None:
    """Run `args` (a datagen command line writing to `out`) to the end; run it again, SIGKILL
    it once `after` items are done, continue with --resume: the files must be identical."""
    import os
    import signal
    import subprocess
    import sys
    import time

    cmd = [sys.executable, "-m", "datagen", *args]
    subprocess.run(cmd, check=True, capture_output=True)
    ref = out.rename(out.with_name(out.name + "-ref"))
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / ".done").glob("0*.json"))) < after:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "dataset.json").exists()  # killed before the merge
    subprocess.run([*cmd, "--resume"], check=True, capture_output=True)
    assert tree_digest(out) == tree_digest(ref)
