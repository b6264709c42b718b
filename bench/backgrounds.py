"""Background detail against real captures (issue 38 item 4): the variance of the Laplacian
of the grey image over background pixels (outside every object's mask, dilated by 3 px),
per frame, in the real YCB-Video frames (../shared/data/ycbv_real, both clips, all frames)
and in `datagen render --preset pr` (seed 0, its default objects and settings) with the
YCB-Video camera model (the real clips' intrinsics and camera hold) and with the default
camera. Target: our median within 50 % of the real median. Ours go through `render`'s
default colour camera (`--rgb-sensor xtion`: its blur lowers the number, its noise raises
it), as the real frames went through the Xtion's. Scenes are few (6 x 2 views by the
documented command): which table kinds and clutter they draw moves the median by tens of
percent. bench/rgb_realism.py measures the same statistic behind the real frames' objects.

    PYTHONPATH=. .venv/bin/python bench/backgrounds.py [--scenes 3] [--views 3]

Before/after: the same command with PYTHONPATH set to a checkout of the older code.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np

from datagen.jobs.render import run_render
from datagen.scene.config import RenderConfig

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ycbv_real" / "data"


def laplacian_var(rgb_bgr: np.ndarray, objects: np.ndarray) -> float:
    """Variance of the 3 x 3 Laplacian of the grey image outside `objects` dilated 3 px."""
    g = cv2.cvtColor(rgb_bgr, cv2.COLOR_BGR2GRAY).astype(np.float64)
    lap = cv2.Laplacian(g, cv2.CV_64F)
    bg = cv2.dilate(objects.astype(np.uint8), np.ones((7, 7), np.uint8)) == 0
    return float(lap[bg].var())


def real_frames() -> list[float]:
    out = []
    for color in sorted(REAL.glob("*/*-color.png")):
        img = cv2.imread(str(color))
        label = cv2.imread(str(color).replace("-color.png", "-label.png"), cv2.IMREAD_UNCHANGED)
        if img is not None and label is not None:
            out.append(laplacian_var(img, label > 0))
    return out


def rendered(out: Path) -> list[float]:
    vals = []
    for rgb in sorted(out.glob("train_pbr/*/rgb/*")):
        img = cv2.imread(str(rgb))
        objects = np.zeros(img.shape[:2], bool)
        for m in (rgb.parent.parent / "mask_visib").glob(rgb.stem + "_*.png"):
            objects |= cv2.imread(str(m), cv2.IMREAD_GRAYSCALE) > 0
        vals.append(laplacian_var(img, objects))
    return vals


def _row(name: str, vals: list[float], real: float | None) -> str:
    med = float(np.median(vals))
    rel = f", {med / real:.2f} x real" if real else ""
    return (f"{name:28s} {len(vals):3d} frames  median {med:7.0f}  "
            f"[{min(vals):.0f} .. {max(vals):.0f}]{rel}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=3)
    ap.add_argument("--views", type=int, default=3)
    args = ap.parse_args()
    real = real_frames() if REAL.is_dir() else []
    ref = float(np.median(real)) if real else None
    if real:
        print(_row("real YCB-Video (0000, 0001)", real, None))
    else:
        print(f"real frames: skipped ({REAL} not found)")
    tmp = Path(tempfile.mkdtemp())
    for name, extra in (("ours, ycbv camera", {"camera_model": "ycbv"}),
                        ("ours, default camera", {})):
        fields = RenderConfig.model_fields
        if any(k not in fields for k in extra):
            continue
        cfg = RenderConfig(scenes=args.scenes, views=args.views, preset="pr", **extra)
        out = tmp / name.replace(" ", "_").replace(",", "")
        run_render(cfg, out, seed=0)
        print(_row(name, rendered(out), ref))


if __name__ == "__main__":
    main()
