"""Benchmark `label-icp` on a synthetic capture with known poses: seconds per stage
(odometry, fusion, registration per object, propagation) and the error of every recovered
pose, with the given trajectory and with the estimated one.

The capture is `datagen sample-dataset --layout capture`: a 640x480 orbit of `--frames`
frames (60 by default) around 3 objects (the shipped mallet and spatula and the YCB-Video
mustard bottle from ../shared/data/ycbv_models when present, else the shipped screwdriver),
with Kinect-style depth noise and missing pixels at edges and grazing angles. Initial
guesses are the true poses moved 3 cm and turned 20 degrees about a random axis.

    .venv/bin/python bench/label_icp.py [--frames 60] [--per-frame] [--global]

Prints one table per run: the stage seconds, then per object ADD (mm; ADD-S for objects
with a symmetry in their spec), coverage, fitness, inlier RMSE and seconds to register; and
for the estimated trajectory its largest camera-position error against the truth.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from datagen.jobs.label_icp import IcpConfig, run_label_icp
from datagen.jobs.sample_capture import make_capture, perturbed_init
from datagen.paths import specs_dir
from datagen.specs.load import load_named

YCBV = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "ycbv_models"


def pose_error_mm(model, T_est: np.ndarray, T_true: np.ndarray) -> tuple[str, float]:
    pts = np.asarray(model.mesh.vertices)
    pe = pts @ T_est[:3, :3].T + T_est[:3, 3]
    pg = pts @ T_true[:3, :3].T + T_true[:3, 3]
    if model.spec.symmetry.type != "none":
        return "ADD-S", 1000 * float(cKDTree(pe).query(pg)[0].mean())
    return "ADD", 1000 * float(np.linalg.norm(pe - pg, axis=1).mean())


def frame_errors(out: Path, models: dict, truth: dict, names: list[str]) -> dict:
    """The error (mm) of every label written: each frame's T_cam_obj in scene_gt.json against
    the true one, inverse(T_world_cam) . T_world_obj of the truth."""
    import json

    gt = json.loads((out / "train" / "000000" / "scene_gt.json").read_text())
    by_id = {models[n].id: n for n in names}
    errs: dict[str, list[float]] = {n: [] for n in names}
    for im, insts in gt.items():
        T_wc = np.asarray(truth["trajectory"][int(im)])
        for g in insts:
            name = by_id[g["obj_id"]]
            T = np.eye(4)
            T[:3, :3] = np.reshape(g["cam_R_m2c"], (3, 3))
            T[:3, 3] = np.asarray(g["cam_t_m2c"]) / 1000
            T_true = np.linalg.inv(T_wc) @ np.asarray(truth["objects"][name])
            errs[name].append(pose_error_mm(models[name], T, T_true)[1])
    return errs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--per-frame", action="store_true", help="also polish every frame")
    ap.add_argument("--global", dest="global_init", action="store_true",
                    help="find the objects by FPFH + RANSAC instead of from guesses")
    args = ap.parse_args()

    ycbv = (YCBV / "006_mustard_bottle" / "textured_simple.obj").is_file()
    names = ["mallet", "spatula", "006_mustard_bottle" if ycbv else "screwdriver"]
    models_dirs = [YCBV] if ycbv else []
    models = load_named(specs_dir(), names, models_dirs)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "capture"
        truth = make_capture(root, names, frames=args.frames, seed=3, models_dirs=models_dirs)
        init = Path(tmp) / "init.yaml"
        import yaml

        init.write_text(yaml.safe_dump(perturbed_init(truth["objects"])))
        print(f"capture: {args.frames} frames 640x480, objects {', '.join(names)}")
        blind = Path(tmp) / "blind"  # the same capture without its trajectory.txt
        shutil.copytree(root, blind, symlinks=True)
        (blind / "trajectory.txt").unlink()
        for label, cap in (("given trajectory", root), ("estimated trajectory", blind)):
            cfg = IcpConfig(capture=str(cap), objects=names, models=[str(m) for m in models_dirs],
                            init="" if args.global_init else str(init),
                            global_init=args.global_init, per_frame=args.per_frame)
            out = Path(tmp) / f"out-{label.split()[0]}"
            man = run_label_icp(cfg, out)
            secs = man["run"]["seconds"]
            print(f"\n== {label}" + (" (--global)" if args.global_init else ""))
            print("  seconds: " + ", ".join(f"{k} {v:.2f}" for k, v in secs.items()) +
                  f"; total {sum(secs.values()):.1f}")
            print(f"  {'object':<22}{'world error':>14}{'frames mean/max':>17}{'coverage':>10}"
                  f"{'fitness':>9}{'RMSE mm':>9}{'reg s':>7}")
            per_frame = frame_errors(out, models, truth, names)
            for name, o in man["objects"].items():
                kind, err = pose_error_mm(models[name], np.asarray(o["T_world_obj"]),
                                          np.asarray(truth["objects"][name]))
                fe = per_frame[name]
                print(f"  {name:<22}{kind:>6} {err:5.2f} mm{np.mean(fe):>9.2f} /{np.max(fe):5.2f}"
                      f"{o['coverage']:>10.3f}"
                      f"{o['fitness']:>9.3f}{o['rmse_mm']:>9.2f}{o['seconds']:>7.2f}")
            if man["trajectory"]["source"] == "estimated":
                from datagen.capture.reader import read_tum

                est = read_tum(out / "trajectory.txt", args.frames)
                errs = [np.linalg.norm(a[:3, 3] - np.asarray(b)[:3, 3])
                        for a, b in zip(est, truth["trajectory"], strict=True)]
                print(f"  camera position error: mean {1000 * np.mean(errs):.1f} mm, "
                      f"max {1000 * np.max(errs):.1f} mm; worst edge "
                      f"{man['trajectory']['worst_edges'][0]}")


if __name__ == "__main__":
    main()
