"""How realistic `datagen render`'s colour images are, measured on its own outputs:

- shadow ring ratio: P10 luminance of table-top pixels 2-12 px around the objects over that
  of table-top pixels 35-45 px away (1.00: no shadows);
- blended edge pixels: the share of object-silhouette pixels whose luminance lies between
  the inside and outside neighbours' (anti-aliasing), where the two differ by 20+ levels;
- DR colour spread: per object class, the spread (Lab, sqrt of summed variances) of its
  mean colour across DR images, averaged over classes;
- part colour distance: per instance of an untextured YCB-Video mesh in PR, the largest
  Lab distance between the mean colours of its parts (label colours drawn into RGB: ~100),
  median over instances (needs ../shared/data/ycbv_real; skipped without it);
- seconds per image of PR runs (older versions: with pybullet's EGL and TinyRenderer).

    .venv/bin/python bench/realism.py [--scenes 3] [--views 4]

Before/after: run the same script with PYTHONPATH set to a checkout of the older code.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from datagen.jobs.render import run_render
from datagen.scene.config import RenderConfig

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ycbv_real" / "models"


def _frames(out: Path):  # noqa: ANN202 - yields (rgb, masks {ann: (cat, mask)}, record)
    from pycocotools import mask as mask_util

    coco = json.loads((out / "coco" / "objects.json").read_text())
    anns: dict[int, list] = {}
    for a in coco["annotations"]:
        anns.setdefault(a["image_id"], []).append(a)
    cams = {}
    for im in coco["images"]:
        scene = out / Path(im["file_name"]).parent.parent
        if scene not in cams:
            cams[scene] = json.loads((scene / "scene_camera.json").read_text())
        rgb = cv2.imread(str(out / im["file_name"]))[..., ::-1]
        depth = cv2.imread(str(out / im["file_name"]).replace("/rgb/", "/depth/")
                           .replace(".jpg", ".png"), -1).astype(np.float64) * 1e-4
        masks = [(a["category_id"], mask_util.decode(a["segmentation"]).astype(bool))
                 for a in anns.get(im["id"], [])]
        yield rgb, depth, masks, cams[scene][str(im["im_id"])], im


def _lum(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float64)


def _table_top(depth: np.ndarray, cam: dict) -> np.ndarray:
    K = np.asarray(cam["cam_K"]).reshape(3, 3)
    R = np.asarray(cam["cam_R_w2c"]).reshape(3, 3)
    t = np.asarray(cam["cam_t_w2c"]) / 1000.0
    v, u = np.indices(depth.shape)
    pts = np.stack([(u - K[0, 2]) / K[0, 0] * depth, (v - K[1, 2]) / K[1, 1] * depth, depth], -1)
    world = (pts - t) @ R  # R^T (p - t)
    return (depth > 0) & (np.abs(world[..., 2]) < 0.006)  # 6 mm: z-buffer steps of old depth


def _dilate(m: np.ndarray, r: int) -> np.ndarray:
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.dilate(m.astype(np.uint8), k) > 0


def shadow_ring(out: Path) -> float:
    ratios = []
    for rgb, depth, masks, cam, _ in _frames(out):
        if not masks:
            continue
        objs = np.any([m for _, m in masks], axis=0)
        top = _table_top(depth, cam) & ~_dilate(objs, 1)
        ring = top & _dilate(objs, 12) & ~_dilate(objs, 2)
        far = top & _dilate(objs, 45) & ~_dilate(objs, 35)
        if ring.sum() > 50 and far.sum() > 50:
            lum = _lum(rgb)
            ratios.append(np.percentile(lum[ring], 10) / max(np.percentile(lum[far], 10), 1))
    return float(np.median(ratios)) if ratios else float("nan")


def blended_edges(out: Path) -> float:
    hits = total = 0
    for rgb, _, masks, _, _ in _frames(out):
        lum = _lum(rgb)
        for _, m in masks:
            inner = m & ~cv2.erode(m.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
            core = cv2.erode(m.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
            outside = ~_dilate(m, 1)
            k = np.ones((5, 5), np.float64)
            s_in = cv2.filter2D(lum * core, -1, k)
            n_in = cv2.filter2D(core.astype(np.float64), -1, k)
            s_out = cv2.filter2D(lum * outside, -1, k)
            n_out = cv2.filter2D(outside.astype(np.float64), -1, k)
            ok = inner & (n_in > 0) & (n_out > 0)
            a, b = s_in[ok] / n_in[ok], s_out[ok] / n_out[ok]
            x = lum[ok]
            big = np.abs(a - b) >= 20
            lo, hi = np.minimum(a, b), np.maximum(a, b)
            margin = 0.1 * (hi - lo)
            hits += int(((x > lo + margin) & (x < hi - margin) & big).sum())
            total += int(big.sum())
    return hits / max(total, 1)


def _lab(rgb_pixels: np.ndarray) -> np.ndarray:
    px = rgb_pixels.reshape(-1, 1, 3).astype(np.float32) / 255.0
    return cv2.cvtColor(px, cv2.COLOR_RGB2LAB).reshape(-1, 3)


def dr_colour_spread(out: Path) -> float:
    means: dict[int, list] = {}
    for rgb, _, masks, _, _ in _frames(out):
        for cat, m in masks:
            if m.sum() > 200:
                means.setdefault(cat, []).append(_lab(rgb[m]).mean(0))
    spreads = [float(np.sqrt(np.var(np.asarray(v), axis=0).sum())) for v in means.values()
               if len(v) >= 3]
    return float(np.mean(spreads)) if spreads else float("nan")


def part_colour_distance(out: Path) -> float:
    dists = []
    for rgb, _, _, _, im in _frames(out):
        # part_label: uint16, 1000 x (gt + 1) + part_id (docs/formats.md)
        lab = cv2.imread(str(out / im["part_label_file"]), -1).astype(np.int64)
        inst, part = lab // 1000, lab % 1000
        for i in np.unique(inst[lab > 0]):
            cols = [_lab(rgb[(inst == i) & (part == k)]).mean(0)
                    for k in np.unique(part[inst == i]) if k > 0 and
                    ((inst == i) & (part == k)).sum() > 100]
            if len(cols) >= 2:
                dists.append(max(float(np.linalg.norm(a - b)) for a in cols for b in cols))
    return float(np.median(dists)) if dists else float("nan")


def timed(cfg: RenderConfig, out: Path) -> float:
    t = time.perf_counter()
    run_render(cfg, out, seed=0, overwrite=True)
    return (time.perf_counter() - t) / (cfg.scenes * cfg.views)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=3)
    ap.add_argument("--views", type=int, default=4)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    base = {"scenes": args.scenes, "views": args.views, "objects_per_scene": (4, 5)}
    renderers = ("egl", "tiny") if "renderer" in RenderConfig.model_fields else ("rays",)
    for renderer in renderers:  # older versions drew with pybullet's renderers
        pr = tmp / f"pr-{renderer}"
        extra = {"renderer": renderer} if renderer != "rays" else {}
        spi = timed(RenderConfig(**base, preset="pr", **extra), pr)
        print(f"{renderer:4s} PR: {spi:.2f} s/image, shadow ring ratio {shadow_ring(pr):.3f}, "
              f"blended edge pixels {blended_edges(pr):.3f}")
    dr = tmp / "dr"
    run_render(RenderConfig(**{**base, "scenes": max(args.scenes, 6), "views": 2},
                            preset="dr"), dr, seed=0)
    print(f"DR colour spread of an object's mean colour: {dr_colour_spread(dr):.1f} Lab")
    if SHARED.is_dir():
        ycb = tmp / "ycb"
        objs = ["035_power_drill", "025_mug", "019_pitcher_base", "037_scissors"]
        run_render(RenderConfig(**base, preset="pr", objects=objs, models=[str(SHARED)]), ycb,
                   seed=0)
        print(f"untextured YCB-Video meshes, largest Lab distance between parts' mean "
              f"colours: {part_colour_distance(ycb):.1f} (median over instances)")
    else:
        print(f"part colour distance: skipped ({SHARED} not found)")


if __name__ == "__main__":
    main()
