"""Real Xtion frames beside an older datagen's drawing and this one's, the same objects at
the same GT poses: issue 38's before/after figure.

    .venv/bin/python bench/rgb_before_after.py --baseline ../wt-d4858c0 \
        --out docs/images/rgb_before_after.png

For the frames bench/rgb_realism.py takes of ../shared/data/ycbv_real (`--frames` per clip),
both drawings, and the table of that bench's statistics for real | before | after (as
drawn and through the camera); the figure shows `--figure-frames` (clip/frame):

- "after": this checkout's drawing as bench/rgb_realism.py makes it (the real table's
  size, colour and floor, render's room, clutter and PR light around the real objects) and
  through the default colour camera (`--rgb-sensor xtion`) in the clip's camera state;
- "before": the `--baseline` checkout's code (a git worktree of an older commit), run in a
  child process with that checkout first on PYTHONPATH: its room (`draw_room`,
  `environment_boxes`), its PR table material tinted to the real table's median colour,
  its object materials, its PR lighting and its ray-cast shading, at the real camera and
  poses. The older code had no colour camera model: its image is the picture.

The child gets the frames (camera, poses, table frame and colour) in a pickle, so the
older code needs only the drawing functions the script calls (present at d4858c0).
"""

from __future__ import annotations

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def fail(msg: str) -> None:
    """Bad input: one line on stderr, exit code 2."""
    print(f"error: {msg}", file=sys.stderr)
    sys.exit(2)


def draw_before(frames_pkl: Path, out_pkl: Path) -> None:
    """In the child: each frame drawn by the code on PYTHONPATH (the baseline)."""
    import dataclasses

    from datagen.geometry.camera import Camera
    from datagen.geometry.se3 import inv_T
    from datagen.render.materials import solid
    from datagen.render.shading import ShadeScene
    from datagen.scene.config import RenderConfig
    from datagen.scene.environments import draw_room, environment_boxes
    from datagen.scene.lights import pr_lighting
    from datagen.scene.looks import add_environment, add_object, env_materials, pr_materials
    from datagen.scene.world import setup

    frames = pickle.loads(frames_pkl.read_bytes())
    cfg = RenderConfig(preset="pr", objects=frames["classes"], models=[frames["models"]])
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        ctx = setup({"render": cfg.model_dump(mode="json"), "mask_format": "rle"}, Path(tmp))
        for k, fr in enumerate(frames["frames"]):
            rng = np.random.default_rng(k)
            T_world_cam = inv_T(fr["T_cam_world"])
            shade = ShadeScene()
            for i, (name, T) in enumerate(zip(fr["names"], fr["poses"], strict=True)):
                m = ctx.models[name]
                add_object(shade, m, T_world_cam @ T, pr_materials(m), i + 1)
            room = draw_room(ctx.physics.support, rng, True)
            boxes = environment_boxes(ctx.physics.support, True, room)
            mats, _ = env_materials(boxes, True, "table", rng, ctx.surfaces)
            rgb = np.asarray(fr["table_rgb"])
            for j, (b, mat) in enumerate(zip(boxes, mats, strict=True)):
                if b.role != "support":
                    continue
                if mat.image is None:
                    mats[j] = solid(rgb, mat.roughness, mat.specular, mat.name)
                else:
                    med = np.maximum(np.median(mat.image.reshape(-1, 3), 0), 1.0)
                    img = np.clip(mat.image * (rgb * 255.0 / med), 0, 255) + 0.5
                    mats[j] = dataclasses.replace(mat, image=img.astype(np.uint8))
            add_environment(shade, boxes, mats)
            h, w = fr["shape"]
            shaded = shade.render(Camera(fr["K"], w, h), fr["T_cam_world"],
                                  pr_lighting(rng, np.zeros(3)), np.random.default_rng([k, 1]))
            out.append(shaded.rgb)
        ctx.close()
    out_pkl.write_bytes(pickle.dumps(out))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", type=Path, required=True,
                    help="a checkout of the older code (e.g. git worktree add ../b d4858c0)")
    ap.add_argument("--out", type=Path, default=HERE.parent / "docs/images/rgb_before_after.png")
    ap.add_argument("--frames", type=int, default=10,
                    help="per clip (of 20), for the table of bench/rgb_realism.py's statistics")
    ap.add_argument("--figure-frames", nargs="+",
                    help="the frames of the figure (among those; default the first of each "
                    "clip)")
    ap.add_argument("--bake-frames", help="draw both with textures baked from these frames "
                    "(as bench/rgb_realism.py --bake-frames) and take the other frames")
    ap.add_argument("--draw-before", nargs=2, type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.draw_before:
        draw_before(*args.draw_before)
        return
    if not (args.baseline / "datagen").is_dir():
        fail(f"--baseline {args.baseline} is not a datagen checkout")
    if args.frames < 1:
        fail("--frames must be at least 1")
    here = args.out.resolve()
    for root in (args.baseline.resolve(), (HERE.parent.parent / "shared").resolve()):
        if here.is_relative_to(root):
            fail(f"--out {args.out}: inside {root}, an input; write the figure elsewhere")
    import cv2
    import rgb_realism as rr

    from datagen.scene.config import RenderConfig
    from datagen.scene.world import setup

    if not rr.ROOT.is_dir():
        fail(f"real data not found at {rr.ROOT}")
    classes = (rr.ROOT / "classes.txt").read_text().split()
    models, skip = rr.models_and_skipped(args.bake_frames)
    frames = list(rr.real_frames(args.frames, skip))
    names = [fr["name"] for fr in frames]
    if args.figure_frames is None:
        args.figure_frames = [min(n for n in names if n.startswith(c))
                              for c in sorted({n.split("/")[0] for n in names})]
    if not set(args.figure_frames) <= set(names):
        fail(f"--figure-frames: not all of {args.figure_frames} are among the frames taken "
             f"({names[0]} ... {names[-1]})")
    cfg = RenderConfig(preset="pr", objects=classes, models=[str(models)],
                       camera_model="ycbv")
    after, drawn_none, labels = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        ctx = setup({"render": cfg.model_dump(mode="json"), "mask_format": "rle"}, Path(tmp))
        for k, fr in enumerate(frames):
            drawn, cls = rr.render_frame(ctx, ctx.models, fr, k)
            drawn_none.append(drawn["none"])
            labels.append(cls)
            after.append(rr.through_xtion(drawn["xtion"], fr, 0, k)[0])
        ctx.close()
        keep = ("K", "poses", "names", "T_cam_world", "table_rgb")
        payload = {"classes": classes, "models": str(models),
                   "frames": [{**{k: fr[k] for k in keep}, "shape": fr["label"].shape}
                              for fr in frames]}
        fin, fout = Path(tmp) / "frames.pkl", Path(tmp) / "before.pkl"
        fin.write_bytes(pickle.dumps(payload))
        env = {**os.environ, "PYTHONPATH": str(args.baseline.resolve()),
               "OPENBLAS_NUM_THREADS": "1"}
        subprocess.run([sys.executable, __file__, "--baseline", str(args.baseline),
                        "--draw-before", str(fin), str(fout)], check=True, env=env)
        before = pickle.loads(fout.read_bytes())
    ref = subprocess.run(["git", "-C", str(args.baseline), "rev-parse", "--short", "HEAD"],
                         capture_output=True, text=True)
    name = ref.stdout.strip() if ref.returncode == 0 else args.baseline.name
    clips = [n.split("/")[0] for n in names]
    cols = {"real": rr.image_stats([(fr["rgb"], fr["label"]) for fr in frames], clips),
            f"before {name}": rr.image_stats(list(zip(before, labels, strict=True)), clips),
            "after none": rr.image_stats(list(zip(drawn_none, labels, strict=True)), clips),
            "after xtion": rr.image_stats(list(zip(after, labels, strict=True)), clips)}
    print(f"{len(frames)} real frames; the objects at their GT poses; ours / real in ()")
    print("| statistic | " + " | ".join(cols) + " |")
    print("|---" * (len(cols) + 1) + "|")
    for key, real in cols["real"].items():
        if key.startswith("_") or not np.isfinite(real):
            continue
        cells = [f"{real:.3f}"] + [f"{c[key]:.3f} ({c[key] / real:.2f})" if real else
                                   f"{c[key]:.3f}" for c in list(cols.values())[1:]]
        print(f"| {key} | " + " | ".join(cells) + " |")
    rows = []
    for fr, b, a in zip(frames, before, after, strict=True):
        if fr["name"] not in args.figure_frames:
            continue
        tiles = []
        for img, text in ((fr["rgb"], f"real Xtion {fr['name']}"),
                          (b, f"before ({name})"), (a, "after (xtion)")):
            tile = np.ascontiguousarray(img[..., ::-1])
            cv2.putText(tile, text, (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 2)
            tiles.append(tile)
        rows.append(np.hstack(tiles))
    if not cv2.imwrite(str(args.out), cv2.resize(np.vstack(rows), None, fx=0.5, fy=0.5,
                                                 interpolation=cv2.INTER_AREA)):
        fail(f"--out {args.out}: could not write the figure there")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
