"""Regenerate the pictures in docs/ from a demo dataset and a parts-from-poses run.

    .venv/bin/datagen demo --out outputs/demo && .venv/bin/python docs/make_figures.py outputs/demo
    .venv/bin/datagen sample-dataset outputs/sample-ycbv
    .venv/bin/datagen parts-from-poses outputs/sample-ycbv --out outputs/sample-ycbv-parts
    .venv/bin/python docs/make_figures.py --pfp outputs/sample-ycbv outputs/sample-ycbv-parts
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

from datagen.viz import coco_overlay, grid

DOCS = Path(__file__).resolve().parent


def main(root: Path) -> None:
    views = {v: json.loads((root / f"coco/{v}.json").read_text())
             for v in ("objects", "parts", "affordances")}
    rows = []
    for image in views["objects"]["images"][:2]:
        rgb = cv2.imread(str(root / image["file_name"]))[..., ::-1]
        rows.append([rgb] + [coco_overlay(rgb, views[v], image["id"]) for v in views])
    tiles = [cv2.resize(t, (400, 300), interpolation=cv2.INTER_AREA) for r in rows for t in r]
    for k, title in enumerate(["RGB", "objects.json", "parts.json", "affordances.json"]):
        cv2.putText(tiles[k], title, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2)
    out = DOCS / "images" / "demo_overlay.png"
    out.parent.mkdir(exist_ok=True)
    cv2.imwrite(str(out), grid(tiles, 4)[..., ::-1])
    rec = json.loads((root / ".done/000000.json").read_text())
    depth = cv2.imread(str(root / rec["files"]["depth"]), cv2.IMREAD_UNCHANGED).astype(float)
    aff = cv2.imread(str(root / rec["files"]["affordance_label"]), cv2.IMREAD_UNCHANGED)
    part = cv2.imread(str(root / rec["files"]["part_label"]), cv2.IMREAD_UNCHANGED)
    d = np.where(depth > 0, 255 - 255 * (depth - depth[depth > 0].min()) /
                 max(np.ptp(depth[depth > 0]), 1), 0).astype(np.uint8)
    tiles = [cv2.applyColorMap(d, cv2.COLORMAP_VIRIDIS)[..., ::-1],
             cv2.applyColorMap((aff * 25).astype(np.uint8), cv2.COLORMAP_JET)[..., ::-1],
             cv2.applyColorMap(((part % 1000) * 60 + (part // 1000) * 37 % 255).astype(np.uint8),
                               cv2.COLORMAP_HSV)[..., ::-1]]
    tiles = [np.where((depth > 0)[..., None], t, 255).astype(np.uint8) for t in tiles]
    tiles = [cv2.resize(t, (400, 300), interpolation=cv2.INTER_NEAREST) for t in tiles]
    for t, title in zip(tiles, ["depth/", "affordance_label/", "part_label/"], strict=True):
        cv2.putText(t, title, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2)
    cv2.imwrite(str(DOCS / "images" / "label_images.png"), grid(tiles, 3)[..., ::-1])


def parts_from_poses(dataset: Path, root: Path) -> None:
    """RGB | the dataset's label.png | parts.json | affordances.json, two frames."""
    views = {v: json.loads((root / f"coco/{v}.json").read_text())
             for v in ("parts", "affordances")}
    tiles = []
    for image in views["parts"]["images"][:2]:
        rgb = cv2.imread(str(dataset / image["file_name"]))[..., ::-1]
        label = cv2.imread(str(dataset / image["file_name"].replace("-color", "-label")),
                           cv2.IMREAD_UNCHANGED)
        lab = cv2.applyColorMap((label * 70 % 255).astype(np.uint8), cv2.COLORMAP_JET)[..., ::-1]
        lab = np.where((label > 0)[..., None], lab, 255).astype(np.uint8)
        tiles += [rgb, lab] + [coco_overlay(rgb, views[v], image["id"]) for v in views]
    tiles = [cv2.resize(t, (400, 300), interpolation=cv2.INTER_AREA) for t in tiles]
    for k, title in enumerate(["RGB", "dataset -label.png", "parts.json", "affordances.json"]):
        cv2.putText(tiles[k], title, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2)
    cv2.imwrite(str(DOCS / "images" / "parts_from_poses.png"), grid(tiles, 4)[..., ::-1])


if __name__ == "__main__":
    if sys.argv[1:2] == ["--pfp"]:
        parts_from_poses(Path(sys.argv[2]), Path(sys.argv[3]))
    else:
        main(Path(sys.argv[1] if len(sys.argv) > 1 else "outputs/demo"))
