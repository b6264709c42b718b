"""docs/images/bake_textures.png: a real YCB-Video frame | the same objects at its GT poses
drawn by render's ray-cast shading with their flat spec colours | drawn with the textures
bake-textures made from the clip's frames 1-10 (the frame itself is held out).

    .venv/bin/python docs/bake_figure.py BAKED_MODELS [--clip ../shared/data/ycbv_real/data/0001]
                                         [--frame 15]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
from scipy.io import loadmat

from datagen.geometry.camera import Camera
from datagen.paths import specs_dir
from datagen.render.shading import AreaLight, Lighting, ShadeScene
from datagen.scene.looks import add_object, pr_materials
from datagen.specs.load import load_named

REPO = Path(__file__).resolve().parents[1]
CLIP = REPO.parent / "shared" / "data" / "ycbv_real" / "data" / "0001"


def shaded(names: list[str], poses: list[np.ndarray], models_dir: Path, cam: Camera,
           background: np.ndarray) -> np.ndarray:
    models = load_named(specs_dir(), names, [models_dir])
    scene = ShadeScene()
    for i, (n, T) in enumerate(zip(names, poses, strict=True)):
        add_object(scene, models[n], T, pr_materials(models[n]), i + 1)
    light = Lighting((AreaLight((0.3, -0.6, -0.2), 0.3, intensity=1.6, reference_m=1.0),),
                     (0.35, 0.35, 0.35))
    return scene.render(cam, np.eye(4), light, np.random.default_rng(0),
                        background=background).rgb


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("baked", type=Path)
    ap.add_argument("--clip", type=Path, default=CLIP)
    ap.add_argument("--frame", type=int, default=15)
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "images" / "bake_textures.png")
    a = ap.parse_args()
    classes = (a.clip.parents[1] / "classes.txt").read_text().split()
    base = a.clip / f"{a.frame:06d}"
    meta = loadmat(f"{base}-meta.mat")
    real = cv2.imread(f"{base}-color.png")[..., ::-1]
    names, poses = [], []
    for k, c in enumerate(np.asarray(meta["cls_indexes"]).ravel()):
        T = np.eye(4)
        T[:3] = meta["poses"][:, :, k]
        names.append(classes[int(c) - 1])
        poses.append(T)
    h, w = real.shape[:2]
    cam = Camera(np.asarray(meta["intrinsic_matrix"], float), w, h)
    grey = np.full_like(real, 60)
    flat = shaded(names, poses, a.clip.parents[1] / "models", cam, grey)
    baked = shaded(names, poses, a.baked, cam, grey)
    label = cv2.imread(f"{base}-label.png", cv2.IMREAD_UNCHANGED)
    ys, xs = np.nonzero(label > 0)
    y0, y1 = max(0, ys.min() - 15), min(h, ys.max() + 15)
    x0, x1 = max(0, xs.min() - 15), min(w, xs.max() + 15)
    tiles = []
    for img, title in ((real, f"real {a.clip.name}/{a.frame:06d}"), (flat, "flat colours"),
                       (baked, "baked (frames 1-10)")):
        t = np.ascontiguousarray(img[y0:y1, x0:x1])
        cv2.putText(t, title, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3)
        cv2.putText(t, title, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
        tiles.append(t)
    cv2.imwrite(str(a.out), np.hstack(tiles)[..., ::-1])
    print(f"wrote {a.out}")  # noqa: T201 - a script


if __name__ == "__main__":
    main()
