"""Time the label renderer: 5 objects at 640x480 (and 1280x720), EGL and TinyRenderer.

Prints ms per frame for (a) a bare getCameraImage of the scene and (b) a full label frame
(render + per-instance/part masks). Uses 5 real YCB meshes (~16k faces each) from
../shared/data/ycb_meshes when present, else the shipped tools.

    .venv/bin/python bench/render_labels.py [--frames 30]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from datagen.geometry.camera import Camera
from datagen.geometry.se3 import make_T, random_rotation
from datagen.labels.instances import instance_labels
from datagen.render.lighting import Light
from datagen.render.pybullet_backend import Renderer
from datagen.specs.load import load_object

REPO = Path(__file__).resolve().parent.parent
YCB = REPO.parent / "shared" / "data" / "ycb_meshes"
YCB_SPECS = ["035_power_drill", "006_mustard_bottle", "003_cracker_box", "005_tomato_soup_can",
             "037_scissors"]
TOOLS = ["mallet", "spatula", "wooden_spoon", "screwdriver", "garden_shovel"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=30)
    args = ap.parse_args()
    names = YCB_SPECS if YCB.is_dir() else TOOLS
    models = [load_object(REPO / "part_specs" / f"{n}.yaml", [YCB]) for n in names]
    print(f"objects: {', '.join(names)} "
          f"({np.mean([len(m.mesh.faces) for m in models]):.0f} faces on average)")
    rng = np.random.default_rng(0)
    poses = [make_T(random_rotation(rng), [x, y, 0.8])
             for x, y in [(-0.12, -0.08), (0.12, -0.08), (0.0, 0.0), (-0.12, 0.1), (0.12, 0.1)]]
    for w, h in [(640, 480), (1280, 720)]:
        cam = Camera.from_fxfy(1066.8 * w / 640, 1067.5 * w / 640, (w - 1) / 2, (h - 1) / 2, w, h)
        for backend in ("egl", "tiny"):
            try:
                r = Renderer(backend=backend)  # type: ignore[arg-type]
            except RuntimeError as e:
                print(f"{backend}: unavailable ({e})")
                continue
            uids = r.bodies_for(models)
            for uid, T in zip(uids, poses, strict=True):
                r.set_pose(uid, T)
            r.render(cam, np.eye(4), uids)  # warm-up
            t = time.perf_counter()
            for _ in range(args.frames):
                r._raw_render(cam, np.eye(4), Light())
            bare = (time.perf_counter() - t) / args.frames
            t = time.perf_counter()
            for _ in range(args.frames):
                out, _ = r.render_instances(cam, models, poses)
                instance_labels(out, models, poses)
            full = (time.perf_counter() - t) / args.frames
            print(f"{w}x{h} {r.used:4s}: bare getCameraImage {bare * 1000:6.1f} ms "
                  f"({1 / bare:5.1f}/s) | label frame {full * 1000:6.1f} ms ({1 / full:5.1f}/s)")
            r.close()


if __name__ == "__main__":
    main()
