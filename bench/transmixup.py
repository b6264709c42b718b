"""Benchmark `datagen transmixup`: images/s at 640x480 and 1920x1080 with K = 5 pastes and
JPEG output, for 1 and 2 workers, next to the rate of the bare primitives measured in the
same run (the image decoded once; per paste: warp the patch and its mask, blend the patch;
then RLE-encode the masks and JPEG-encode the image). Also resident memory over a long run.

    .venv/bin/python bench/transmixup.py [--images 400] [--rss-images 10000]

The few-shot set is generated: 3 images per resolution with a noisy background and 6
bottle-sized ellipses each (3 isolated).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from _rss import RssSampler

from datagen.jobs.transmixup import run_transmixup, setup
from datagen.masks import encode_rle
from datagen.transmixup.mix import MixConfig, affine, paste_one


def make_set(root: Path, w: int, h: int) -> Path:
    rng = np.random.default_rng(0)
    (root / "images").mkdir(parents=True)
    images, anns = [], []
    s = w / 640
    for i in range(3):
        img = cv2.GaussianBlur((rng.random((h, w, 3)) * 255).astype(np.uint8), (0, 0), 3 * s)
        for k in range(6):
            m = np.zeros((h, w), np.uint8)
            c = (int(w * (0.15 + 0.14 * k)), int(h * (0.3 + 0.4 * (k % 2))))
            cv2.ellipse(m, c, (int(40 * s), int(18 * s)), float(rng.uniform(0, 180)), 0, 360,
                        1, -1)
            img[m > 0] = (img[m > 0] * 0.5 + rng.integers(0, 255, 3) * 0.5).astype(np.uint8)
            rle = encode_rle(m > 0)
            anns.append({"id": len(anns) + 1, "image_id": i + 1, "category_id": 1,
                         "segmentation": rle, "area": int(m.sum()), "bbox": [0, 0, 1, 1],
                         "iscrowd": 0})
        cv2.imwrite(str(root / "images" / f"{i}.png"), img)
        images.append({"id": i + 1, "file_name": f"images/{i}.png", "width": w, "height": h})
    path = root / "annotations.json"
    path.write_text(json.dumps({"images": images, "annotations": anns,
                                "categories": [{"id": 1, "name": "bottle"}]}))
    return path


def bare_rate(cfg: MixConfig, n: int) -> float:
    """The primitives alone, as the job calls them for n images of K = 5 pastes: copy the
    decoded base image, warp + blend 5 patches, RLE-encode every mask of the image (the base
    image's own and the pasted ones, each from its box), JPEG-encode."""
    ctx = setup({"mix": cfg.model_dump(mode="json"), "seed": 0}, Path(tempfile.mkdtemp()))
    base = ctx.images[ctx.shots[0]]
    base_masks = [i.mask for i in ctx.src.images[ctx.shots[0]].instances]
    h, w = base.shape[:2]
    rng = np.random.default_rng(0)
    t = time.perf_counter()
    for _ in range(n):
        img = base.copy()
        masks = list(base_masks)
        for _k in range(5):
            p = ctx.sources[int(rng.integers(len(ctx.sources)))]
            assert p.rgb is not None
            A, cw, ch = affine(rng, cfg, p.rgb.shape[1], p.rgb.shape[0])
            x0, y0 = int(rng.uniform(0, w - cw)), int(rng.uniform(0, h - ch))
            res = paste_one(img, p, A, cw, ch, x0, y0, 0.6)
            if res is not None:
                masks.append(res)
        for m in masks:
            m.rle()
        cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])
    return n / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--images", type=int, default=400)
    ap.add_argument("--rss-images", type=int, default=10000)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-mix-"))
    print(f"K = 5 pastes, JPEG q95, {os.cpu_count()} CPUs; images/s after start-up (steady)")
    try:
        for w, h in ((640, 480), (1920, 1080)):
            coco = make_set(tmp / f"src{w}", w, h)
            cfg = MixConfig(coco=str(coco), shots=3, num_images=args.images, min_pastes=5,
                            max_pastes=5, region="image")
            bare = bare_rate(cfg, 100)
            rates = []
            for workers in (1, 2):
                out = tmp / f"out{w}-{workers}"
                man = run_transmixup(cfg, out, 0, workers)
                rates.append(man["run"]["steady_items_per_s"])
                shutil.rmtree(out)
            print(f"{w}x{h}: bare primitives {bare:6.1f}/s | 1 worker {rates[0]:6.1f}/s "
                  f"({rates[0] / bare:.2f} of bare) | 2 workers {rates[1]:6.1f}/s "
                  f"({rates[1] / rates[0]:.2f}x)")
        if args.rss_images:
            coco = tmp / "src640" / "annotations.json"
            cfg = MixConfig(coco=str(coco), shots=3, num_images=args.rss_images, min_pastes=5,
                            max_pastes=5, region="image")
            with RssSampler(0.5) as rss:
                man = run_transmixup(cfg, tmp / "rss", 0, 1)
            print(f"memory, {args.rss_images} images (640x480), 1 worker "
                  f"({man['run']['steady_items_per_s']:.1f} images/s): {rss.report()}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
