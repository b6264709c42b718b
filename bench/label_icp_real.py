"""Benchmark `label-icp` on the real YCB-Video clips in ../shared/data/ycbv_real (Asus
Xtion depth, the real meshes, the dataset's GT): per clip and mode (initial guesses = the
GT moved 2 cm and turned 10 degrees, trajectory given; the same with the trajectory
estimated by odometry; --global, no guess) the ADD-S (mm) of every written pose against the
GT, the objects refused, and the seconds per run.

    .venv/bin/python bench/label_icp_real.py [--clips 0000,0001] [--modes given,estimated,global]

Prints one row per clip and mode, then the ADD-S, confidence and the verification terms of
every object; the last line counts the objects under 5 mm and over 10 mm.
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
    from test_label_icp_real import _init, _truth  # the tests' GT reader and guesses

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clips", default="0000,0001")
    ap.add_argument("--modes", default="given,estimated,global")
    args = ap.parse_args()
    if not (REAL / "data").is_dir():
        raise SystemExit(f"needs the real YCB-Video clips in {REAL}")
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


if __name__ == "__main__":
    main()
