"""Benchmark `parts-from-poses`: frames/s of the ray-casting labeler (the default) against
the pybullet labeler (`--labeler render`, how labels were made before), for 1 and 2 workers;
resident memory over a long run and with all 21 YCB-Video models.

A YCB-Video-layout dataset of 640x480 frames with 5 YCB-size objects (the real YCB meshes,
~16k faces each, from ../shared/data/ycb_meshes when present; else the shipped tools) and an
unmodelled occluder is generated once: `--distinct` rendered frames, hard-linked into as many
videos as needed.

    .venv/bin/python bench/parts_from_poses.py [--frames 300] [--rss-frames 2000]

Prints: the bare getCameraImage rate of the same frames (same renderer, same meshes), the
end-to-end rate of each labeler for 1 and 2 workers and their ratios, RSS samples of the
1-worker run, and the peak RSS of a run with all 21 YCB-Video models (../shared/data/
ycbv_models) in one process.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from _rss import RssSampler

from datagen.geometry.camera import Camera
from datagen.jobs.parts_from_poses import PfpConfig, prepare, run_parts_from_poses
from datagen.jobs.sample_dataset import make_sample
from datagen.poses.specmap import load_dataset_model
from datagen.render.lighting import Light
from datagen.render.pybullet_backend import Renderer

REPO = Path(__file__).resolve().parent.parent
YCB = REPO.parent / "shared" / "data" / "ycb_meshes"
YCB_SPECS = ["035_power_drill", "006_mustard_bottle", "003_cracker_box", "005_tomato_soup_can",
             "037_scissors"]
TOOLS = ["mallet", "spatula", "wooden_spoon", "screwdriver", "garden_shovel"]


def build_dataset(root: Path, distinct: int, total: int) -> None:
    names = YCB_SPECS if YCB.is_dir() else TOOLS
    # objects 0.7-1.0 m from the camera, as on the YCB-Video tables
    make_sample(root, "ycbv", names, scenes=1, frames_per_scene=distinct, seed=0,
                models_dirs=[YCB] if YCB.is_dir() else [], distance=(0.7, 1.0))
    src = sorted((root / "data" / "0000").glob("*-meta.mat"))
    keys = []
    for i in range(total):
        video, frame = divmod(i, distinct)
        stem = src[frame].name.removesuffix("-meta.mat")
        d = root / "data" / f"{video:04d}"
        d.mkdir(parents=True, exist_ok=True)
        if video:
            for suffix in ("-meta.mat", "-color.png", "-depth.png", "-label.png"):
                os.link(root / "data" / "0000" / f"{stem}{suffix}", d / f"{stem}{suffix}")
        keys.append(f"{video:04d}/{stem}")
    (root / "image_sets" / "bench.txt").write_text("".join(f"{k}\n" for k in keys))


def bare_rate(cfg: PfpConfig, n: int) -> float:
    """getCameraImage alone, on the same frames, meshes and renderer (untextured, as the
    job renders for labels) as the job."""
    reader, frames, index = prepare(cfg)
    r = Renderer(backend=cfg.renderer, textures=False)
    data = [reader.read(f) for f in frames[:min(n, 40)]]
    models = {k: load_dataset_model(index, reader, k) for k in data[0].objects}
    r.bodies_for([models[k] for k in data[0].objects])
    t = time.perf_counter()
    for i in range(n):
        fr = data[i % len(data)]
        uids = r.bodies_for([models[k] for k in fr.objects])
        for uid, T in zip(uids, fr.poses, strict=True):
            r.set_pose(uid, T)
        r._raw_render(Camera(fr.K, fr.width, fr.height), np.eye(4), Light())
    rate = n / (time.perf_counter() - t)
    r.close()
    return rate


def timed_run(cfg: PfpConfig, out: Path, workers: int) -> tuple[dict, RssSampler]:
    with RssSampler() as rss:
        man = run_parts_from_poses(cfg, out, workers=workers)
    objs = json.loads((out / "coco" / "objects.json").read_text())["annotations"]
    man["run"]["mean_visib_fract"] = float(np.mean([a["visib_fract"] for a in objs]))
    shutil.rmtree(out)
    return man["run"], rss


def all_models_rss(tmp: Path) -> None:
    """Peak RSS of `datagen parts-from-poses` (its own process) on frames that show all 21
    YCB-Video models."""
    import subprocess
    import sys

    models = REPO.parent / "shared" / "data" / "ycbv_models"
    if not models.is_dir():
        print("all 21 YCB-Video models: skipped (../shared/data/ycbv_models absent)")
        return
    names = sorted(p.name for p in models.iterdir() if p.is_dir())
    make_sample(tmp / "all21", "ycbv", names, scenes=1, frames_per_scene=6, seed=0,
                models_dirs=[models], distance=(1.2, 1.6))
    proc = subprocess.Popen([sys.executable, "-m", "datagen", "parts-from-poses",
                             str(tmp / "all21"), "--out", str(tmp / "all21-out")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # the child's own peak: VmHWM of its address space after exec (getrusage would count
    # this process's pages shared at fork)
    peak = 0
    while proc.poll() is None:
        try:
            for line in Path(f"/proc/{proc.pid}/status").read_text().splitlines():
                if line.startswith("VmHWM:"):
                    peak = max(peak, int(line.split()[1]))
        except OSError:
            pass
        time.sleep(0.05)
    print(f"all {len(names)} YCB-Video models in one run (6 frames, exit {proc.returncode}): "
          f"peak RSS {peak / 1024:.0f} MB (target < 500 MB)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=300, help="frames per throughput run")
    ap.add_argument("--rss-frames", type=int, default=2000, help="frames of the memory run "
                    "(0: skip)")
    ap.add_argument("--distinct", type=int, default=40)
    ap.add_argument("--renderer", default="auto", choices=["auto", "egl", "tiny"])
    ap.add_argument("--only-rss", action="store_true", help="only the peak RSS with all 21 "
                    "YCB-Video models (target < 500 MB)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-pfp-"))
    try:
        if args.only_rss:
            all_models_rss(tmp)
            return
        ds = tmp / "ycbv"
        build_dataset(ds, args.distinct, max(args.frames, args.rss_frames))
        base = dict(dataset=str(ds), specs=str(REPO / "part_specs"), split="bench",
                    renderer=args.renderer)
        cfg = PfpConfig(**base, frames=f"0:{args.frames}")  # type: ignore[arg-type]
        names = YCB_SPECS if YCB.is_dir() else TOOLS
        print(f"objects: {', '.join(names)}; 640x480; renderer {args.renderer}; "
              f"{os.cpu_count()} CPUs")
        bare = bare_rate(cfg, args.frames)
        print(f"bare getCameraImage              : {bare:6.1f} frames/s")
        rates = {}
        for labeler in ("render", "rays"):
            c = cfg.model_copy(update={"labeler": labeler})
            s1, _ = timed_run(c, tmp / "o1", 1)
            s2, _ = timed_run(c, tmp / "o2", 2)
            r1, r2 = s1["steady_items_per_s"], s2["steady_items_per_s"]
            rates[labeler] = r1
            print(f"--labeler {labeler:6} 1 worker    : {r1:6.1f} frames/s  "
                  f"[incl. start-up: {s1['items_per_s']:.1f}]")
            print(f"--labeler {labeler:6} 2 workers   : {r2:6.1f} frames/s  ({r2 / r1:.2f}x of "
                  f"1 worker)  [incl. start-up: {s2['items_per_s']:.1f}]")
        print(f"scene: mean visible fraction of the objects {s1['mean_visib_fract']:.2f}")
        print(f"rays / render, 1 worker: {rates['rays'] / rates['render']:.2f}x")
        if args.rss_frames:
            cfg_rss = PfpConfig(**base, frames=f"0:{args.rss_frames}")  # type: ignore[arg-type]
            st, rss = timed_run(cfg_rss, tmp / "o3", 1)
            print(f"memory, {args.rss_frames} frames, 1 worker "
                  f"({st['steady_items_per_s']:.1f} frames/s): {rss.report()}")
            print(f"estimate for YCB-Video (133,827 frames): {133827 / r2 / 3600:.1f} h with 2 "
                  "workers")
        all_models_rss(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
