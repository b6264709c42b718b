"""docs/images/shadows_backgrounds.png: PR views before | after issue 38 items 3-4 (clean
soft shadows, backgrounds with detail), the same command, seed and cameras; with a 3x
crop of each view's region of the largest shadow difference beside it.

    PYTHONPATH=OLD_CHECKOUT .venv/bin/python -m datagen render --preset pr --scenes 2 \\
        --views 5 --seed 0 --out /tmp/before
    .venv/bin/python -m datagen render --preset pr --scenes 2 --views 5 --seed 0 --out /tmp/after
    .venv/bin/python docs/shading_figure.py /tmp/before /tmp/after [--views 0/0,1/3]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

OUT = Path(__file__).resolve().parent / "images" / "shadows_backgrounds.png"


def _rgb(root: Path, scene: int, view: int) -> np.ndarray:
    found = sorted((root / "train_pbr" / f"{scene:06d}" / "rgb").glob(f"{view:06d}.*"))
    if not found:
        raise SystemExit(f"error: {root}: no image of scene {scene} view {view}")
    return cv2.imread(str(found[0]))


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    cv2.rectangle(out, (0, 0), (9 * len(text) + 10, 22), (0, 0, 0), -1)
    cv2.putText(out, text, (5, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                cv2.LINE_AA)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--views", default="0/0,1/3", help="scene/view pairs")
    ap.add_argument("--crop", default="", help="x,y per view (the crop's top-left), ';'")
    args = ap.parse_args()
    crops = [tuple(int(v) for v in c.split(",")) for c in args.crop.split(";") if c]
    rows = []
    for k, sv in enumerate(args.views.split(",")):
        scene, view = (int(v) for v in sv.split("/"))
        a, b = _rgb(args.before, scene, view), _rgb(args.after, scene, view)
        h, w = a.shape[:2]
        cw, ch = w // 4, h // 4
        x, y = crops[k] if k < len(crops) else (w // 2 - cw // 2, h // 2 - ch // 2)
        zoom = [cv2.resize(im[y:y + ch, x:x + cw], (w // 2, h // 2),
                           interpolation=cv2.INTER_NEAREST) for im in (a, b)]
        side = np.concatenate([_label(zoom[0], "before, 2x"), _label(zoom[1], "after, 2x")], 0)
        for im in (a, b):
            cv2.rectangle(im, (x, y), (x + cw, y + ch), (0, 255, 255), 1)
        rows.append(np.concatenate([_label(a, "before"), _label(b, "after"), side], 1))
    OUT.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(OUT), np.concatenate(rows, 0), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"wrote {OUT}")  # noqa: T201 - a script


if __name__ == "__main__":
    main()
