"""Benchmark `label-icp` on the real YCB-Video clips in ../shared/data/ycbv_real (Asus
Xtion depth, the real meshes, the dataset's GT): per clip and mode (initial guesses = the
GT moved 2 cm and turned 10 degrees, trajectory given; the same with the trajectory
estimated by odometry; --global, no guess) the ADD-S (mm) of every written pose against the
GT, the objects refused, and the seconds per run.

    .venv/bin/python bench/label_icp_real.py [--clips 0000,0001] [--modes given,estimated,global]

Prints one row per clip and mode, then the ADD-S, confidence and the verification terms of
every object; the last line counts the objects under 5 mm and over 10 mm.

    .venv/bin/python bench/label_icp_real.py --terms

prints instead the verification terms (coverage, free space, silhouette, colour) of each
object's GT pose and of the same pose slid 1 and 2 cm along the table, turned 10 degrees
about the vertical, flipped, sunk 3 cm into the table and lifted 2 cm: what separates a
right pose from a wrong one on real depth.

    .venv/bin/python bench/label_icp_real.py --write-init 0001 outputs/0001-init.yaml

writes the initial guesses of a clip (the GT moved 2 cm and turned 10 degrees, seed 0: the
ones the rows above start from) as a `label-icp --init` file, and does nothing else.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from datagen.capture.reader import read_tum
from datagen.geometry.se3 import inv_T
from datagen.jobs.label_icp import IcpConfig, run_label_icp

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ycbv_real"
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def main() -> None:
    global REAL
    from real_clips import clip_truth as _truth  # the tests' GT reader and guesses
    from real_clips import write_guesses as _init

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clips", default="0000,0001")
    ap.add_argument("--modes", default="given,estimated,global")
    ap.add_argument("--terms", action="store_true", help="the verification terms of GT poses "
                    "and of the same poses moved")
    ap.add_argument("--write-init", nargs=2, metavar=("CLIP", "FILE"),
                    help="write the clip's initial guesses as a label-icp --init file")
    ap.add_argument("--data", type=Path, default=REAL, help="the YCB-Video folder with the "
                    "clips (data/0000, data/0001, models/, classes.txt); default: %(default)s")
    args = ap.parse_args()
    REAL = args.data
    if not (REAL / "data").is_dir():
        raise SystemExit(f"needs the real YCB-Video clips in {REAL}")
    if args.write_init:
        clip, path = args.write_init
        T_wc0, gt = _truth(REAL / "data" / clip)
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        _init(Path(path), T_wc0, gt, seed=0)
        return
    if args.terms:
        terms(args.clips.split(","), _truth)
        return
    under5 = over10 = total = 0
    for clip in args.clips.split(","):
        folder = REAL / "data" / clip
        T_wc0, gt = _truth(folder)
        for mode in args.modes.split(","):
            with tempfile.TemporaryDirectory() as tmp:
                init = "" if mode == "global" else \
                    str(_init(Path(tmp) / "init.yaml", T_wc0, gt, seed=0))
                cfg = IcpConfig(capture=str(folder), objects=list(gt), init=init,
                                global_init=mode == "global",
                                ignore_trajectory=mode == "estimated")
                t = time.perf_counter()
                try:
                    man = run_label_icp(cfg, Path(tmp) / "out")
                except Exception as e:  # noqa: BLE001 - a refused run is a result here
                    print(f"{clip} {mode:9s} refused: {e}")
                    continue
                seconds = time.perf_counter() - t
                T_w0 = read_tum(Path(tmp) / "out" / "trajectory.txt", 1)[0]
            print(f"{clip} {mode:9s} {len(man['objects'])}/{len(gt)} written, "
                  f"{seconds:.1f} s")
            for name in gt:
                total += 1
                if name not in man["objects"]:
                    r = next(r for r in man["refused"] if r["name"] == name)
                    print(f"    {name:22s} refused: {r['reason']}")
                    continue
                o = man["objects"][name]
                pts = np.loadtxt(REAL / "models" / name / "points.xyz")
                Te = inv_T(T_w0) @ np.asarray(o["T_world_obj"])
                Tg = gt[name]
                pe = pts @ Te[:3, :3].T + Te[:3, 3]
                pg = pts @ Tg[:3, :3].T + Tg[:3, 3]
                adds = 1000 * float(cKDTree(pe).query(pg)[0].mean())
                under5 += adds < 5
                over10 += adds > 10
                print(f"    {name:22s} ADD-S {adds:6.1f} mm  confidence {o['confidence']:.2f} "
                      f"(coverage {o['coverage']:.2f}, free space {o['free_space']:.2f}, "
                      f"silhouette {o['silhouette']:.2f}, colour {o['colour']})")
    print(f"{under5}/{total} objects < 5 mm ADD-S, {over10} written > 10 mm off")


def terms(clips: list[str], truth) -> None:  # noqa: ANN001 - the tests' GT reader
    from scipy.spatial.transform import Rotation

    from datagen.capture.fusion import fuse, remove_support
    from datagen.capture.reader import read_capture
    from datagen.capture.register import ModelCloud
    from datagen.capture.verify import FrameCache, Views, verify
    from datagen.jobs.label_icp import sensor_edges
    from datagen.paths import specs_dir
    from datagen.specs.load import load_named

    def moved(T: np.ndarray, c: np.ndarray, rotvec: tuple = (0, 0, 0),
              t: np.ndarray | tuple = (0, 0, 0)) -> np.ndarray:
        R = Rotation.from_rotvec(rotvec).as_matrix()
        turn = np.eye(4)
        turn[:3, :3], turn[:3, 3] = R, c - R @ c
        out = T @ turn
        out[:3, 3] += t
        return out

    for clip in clips:
        folder = REAL / "data" / clip
        cap = read_capture(folder)
        T_wc0, gt = truth(folder)
        depth = {i: cap.read_depth(i) for i in range(len(cap))}
        scene = remove_support(fuse(cap, cap.trajectory, 0.004, depth), cap.trajectory)
        models = load_named(specs_dir(), list(gt), [cap.models_dir])
        views = Views(cap, cap.trajectory, FrameCache(cap, depth), scene.plane, sensor_edges())
        n = scene.plane[:3]
        side = np.cross(n, [1.0, 0, 0])
        side /= np.linalg.norm(side)
        for name, T in gt.items():
            mc = ModelCloud(models[name])
            Tw, c = T_wc0 @ T, mc.centre
            for what, Tt in (("GT", Tw), ("slid 1 cm", moved(Tw, c, t=0.01 * side)),
                             ("slid 2 cm", moved(Tw, c, t=0.02 * side)),
                             ("turned 10 deg", moved(Tw, c, (0, 0, np.radians(10)))),
                             ("flipped", moved(Tw, c, (np.pi, 0, 0))),
                             ("sunk 3 cm", moved(Tw, c, t=-0.03 * n)),
                             ("lifted 2 cm", moved(Tw, c, t=0.02 * n))):
                e = verify(mc, Tt, views)
                col = "-" if e.colour is None else f"{e.colour:.2f}"
                print(f"{clip} {name:22s} {what:14s} coverage {e.coverage:.2f}  free space "
                      f"{e.free_space:.2f}  silhouette {e.silhouette:.2f}  colour {col}")


if __name__ == "__main__":
    main()
