"""Side by side with bop_toolkit: its `calc_gt_masks.py` + `calc_gt_info.py` against
`datagen parts-from-poses` (1 worker) on the same BOP frames.

The frames are the real YCB-Video frames of ../shared/data/ycbv_real, converted to the BOP
ycbv layout (bop_toolkit knows the dataset: `test` split, scenes 48-59, 640x480): models in
mm with the bounding-box centre at the origin (t_bop = 1000 (t + R c)), depth as stored
(depth_scale 0.1), the dataset's visible masks from -label.png (parts-from-poses cuts parts
by them). The 40 real frames are repeated into scenes of 20 frames up to --frames.

bop_toolkit runs as a user runs it, in its own Python (BOP_TOOLKIT_PYTHON or --bop-python)
from its checkout (BOP_TOOLKIT_DIR or --bop-dir, holding scripts/); its renderer is
--renderer (vispy: EGL, EGL_PLATFORM=surfaceless on a machine without a display). Without
the toolkit the bench says so and times datagen only.

Each tool runs twice as its own process, on the first scene (20 frames) and on all of
them; steady state = the extra frames / the extra time (start-up cancels), end to end =
all frames / the whole time.

    .venv/bin/python bench/bop_toolkit_side_by_side.py [--frames 120] [--renderer vispy]
        [--bop-python /tmp/boptk-venv/bin/python] [--bop-dir /tmp/bop_toolkit]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parent.parent
REAL = REPO.parent / "shared" / "data" / "ycbv_real"
SCENE = 20  # frames per BOP scene
FIRST_SCENE = 48  # ycbv's test scenes are 48-59
#: runs a bop_toolkit script whose parameters are a top-level `p = {...}` dict with some of
#: them set, as a user edits the script (tests/bop_toolkit_run.py does the same)
RUN_P = ("import json, re, sys; s, o = sys.argv[1], json.loads(sys.argv[2]); "
         "src = open(s).read(); m = re.search(r'^p = \\{.*?^\\}\\n', src, flags=re.S | re.M); "
         "src = src[:m.end()] + f'p.update({o!r})\\n' + src[m.end():]; sys.argv = [s]; "
         "exec(compile(src, s, 'exec'), {'__name__': '__main__', '__file__': s})")


def _ply(path: Path, v: np.ndarray, f: np.ndarray) -> None:
    """Binary PLY (x, y, z float; vertex_indices), as bop_toolkit's load_ply reads it."""
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\n"
            "property float x\nproperty float y\nproperty float z\n"
            f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n")
    faces = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", 3)])
    faces["n"], faces["i"] = 3, f
    path.write_bytes(head.encode() + v.astype("<f4").tobytes() + faces.tobytes())


def _models(root: Path, classes: list[str]) -> dict[int, np.ndarray]:
    """models/obj_NNNNNN.ply (mm, bounding-box centre at the origin) and models_info.json;
    returns each object's centre c (metres, YCB-Video model frame)."""
    import trimesh

    from datagen.geometry.mesh import diameter

    (root / "models").mkdir(parents=True)
    info, centres = {}, {}
    for k, name in enumerate(classes, start=1):
        m = trimesh.load(str(REAL / "models" / name / "textured_simple.obj"), force="mesh",
                         process=False, skip_materials=True)
        c = m.bounds.mean(axis=0)
        v = (np.asarray(m.vertices) - c) * 1000.0
        _ply(root / "models" / f"obj_{k:06d}.ply", v, np.asarray(m.faces))
        lo, hi = v.min(0), v.max(0)
        info[str(k)] = {"diameter": diameter(trimesh.Trimesh(v, m.faces, process=False)),
                        **{f"min_{a}": float(lo[i]) for i, a in enumerate("xyz")},
                        **{f"size_{a}": float(hi[i] - lo[i]) for i, a in enumerate("xyz")}}
        centres[k] = c
    (root / "models" / "models_info.json").write_text(json.dumps(info))
    return centres


def build_bop(root: Path, n_frames: int, with_masks: bool) -> None:
    """The real YCB-Video frames as a BOP ycbv tree at `root` (test split)."""
    from scipy.io import loadmat

    classes = [ln.strip() for ln in (REAL / "classes.txt").read_text().splitlines()
               if ln.strip()]
    centres = _models(root, classes)
    real = sorted((REAL / "data").glob("*/*-meta.mat"))
    targets = []
    for s in range(-(-n_frames // SCENE)):
        sid = FIRST_SCENE + s
        sd = root / "test" / f"{sid:06d}"
        for sub in ("rgb", "depth", *(("mask_visib",) if with_masks else ())):
            (sd / sub).mkdir(parents=True)
        cams, gts = {}, {}
        for im in range(1, min(SCENE, n_frames - s * SCENE) + 1):
            meta_path = real[(s * SCENE + im - 1) % len(real)]
            stem = str(meta_path)[:-len("-meta.mat")]
            meta = loadmat(str(meta_path))
            for src, dst in ((f"{stem}-color.png", sd / "rgb" / f"{im:06d}.png"),
                             (f"{stem}-depth.png", sd / "depth" / f"{im:06d}.png")):
                os.link(src, dst)
            K = np.asarray(meta["intrinsic_matrix"], float)
            # YCB-Video depth is 1/10000 m: mm = value x 0.1
            cams[str(im)] = {"cam_K": K.reshape(-1).tolist(),
                             "depth_scale": 1000.0 / float(np.ravel(meta["factor_depth"])[0])}
            label = cv2.imread(f"{stem}-label.png", cv2.IMREAD_UNCHANGED)
            cls = np.asarray(meta["cls_indexes"]).reshape(-1).astype(int)
            gts[str(im)] = []
            for g, ci in enumerate(cls):
                R, t = meta["poses"][:, :3, g], meta["poses"][:, 3, g]
                gts[str(im)].append({"cam_R_m2c": R.reshape(-1).tolist(),
                                     "cam_t_m2c": (1000.0 * (t + R @ centres[ci])).tolist(),
                                     "obj_id": int(ci)})
                if with_masks:
                    cv2.imwrite(str(sd / "mask_visib" / f"{im:06d}_{g:06d}.png"),
                                255 * (label == ci).astype(np.uint8))
                targets.append({"im_id": im, "inst_count": 1, "obj_id": int(ci),
                                "scene_id": sid})
        (sd / "scene_camera.json").write_text(json.dumps(cams))
        (sd / "scene_gt.json").write_text(json.dumps(gts))
    (root / "test_targets_bop19.json").write_text(json.dumps(targets))
    K = cams["1"]["cam_K"]
    (root / "camera.json").write_text(json.dumps(
        {"cx": K[2], "cy": K[5], "fx": K[0], "fy": K[4], "width": 640, "height": 480,
         "depth_scale": 0.1}))


def _timed(cmd: list[str], env: dict | None = None) -> float:
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[:3])} ... failed:\n{r.stderr[-3000:]}")
    return time.perf_counter() - t


def run_bop(py: str, scripts: Path, datasets: Path, renderer: str) -> float:
    """calc_gt_masks.py + calc_gt_info.py on datasets/ycbv (test): seconds."""
    env = {**os.environ, "BOP_PATH": str(datasets), "EGL_PLATFORM": "surfaceless",
           "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "egl")}
    split = ["--dataset", "ycbv", "--dataset_split", "test", "--datasets_path", str(datasets)]
    t = _timed([py, str(scripts / "calc_gt_masks.py"), *split, "--renderer_type", renderer],
               env)
    over = {"dataset": "ycbv", "dataset_split": "test", "dataset_split_type": None,
            "datasets_path": str(datasets), "modality": None, "sensor": None, "delta": 15,
            "renderer_type": renderer}
    return t + _timed([py, "-c", RUN_P, str(scripts / "calc_gt_info.py"), json.dumps(over)],
                      env)


def run_ours(tree: Path, out: Path) -> float:
    shutil.rmtree(out, ignore_errors=True)
    return _timed([sys.executable, "-m", "datagen", "parts-from-poses", str(tree), "--layout",
                   "bop", "--split", "test", "--out", str(out)])


def _rates(t_first: float, t_all: float, n: int) -> tuple[float, float]:
    """(steady frames/s from the difference of the two runs, end-to-end frames/s)."""
    return (n - SCENE) / max(t_all - t_first, 1e-9), n / t_all


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=120, help="frames (a multiple of 20)")
    ap.add_argument("--renderer", default="vispy", choices=["vispy", "cpp", "python"],
                    help="bop_toolkit's renderer")
    ap.add_argument("--bop-python", default=os.environ.get("BOP_TOOLKIT_PYTHON", ""))
    ap.add_argument("--bop-dir", default=os.environ.get("BOP_TOOLKIT_DIR", ""),
                    help="bop_toolkit checkout (its scripts/ are run)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each; the minimum counts")
    args = ap.parse_args()
    if not REAL.is_dir():
        raise SystemExit(f"{REAL} is absent: no real frames to compare on")
    n = max(2 * SCENE, args.frames // SCENE * SCENE)
    scripts = Path(args.bop_dir) / "scripts" if args.bop_dir else None
    have_bop = bool(args.bop_python) and scripts is not None and \
        (scripts / "calc_gt_masks.py").is_file()
    tmp = Path(tempfile.mkdtemp(prefix="bench-boptk-"))
    try:
        for name, frames in (("first", SCENE), ("all", n)):
            build_bop(tmp / f"ours-{name}" / "ycbv", frames, with_masks=True)
            if have_bop:
                build_bop(tmp / f"bop-{name}" / "ycbv", frames, with_masks=False)
        print(f"{n} real YCB-Video frames (640x480, {n // SCENE} BOP scenes), load "
              f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs; min of {args.repeat} runs")
        ours = [min(run_ours(tmp / f"ours-{k}" / "ycbv", tmp / "out")
                    for _ in range(args.repeat)) for k in ("first", "all")]
        o_steady, o_e2e = _rates(*ours, n)
        print(f"datagen parts-from-poses, 1 worker : {o_steady:6.1f} frames/s steady, "
              f"{o_e2e:5.1f} end to end ({ours[1]:.2f} s for {n}, {ours[0]:.2f} s for "
              f"{SCENE})")
        if not have_bop:
            print("bop_toolkit: not run (set BOP_TOOLKIT_PYTHON to its Python and "
                  "BOP_TOOLKIT_DIR to its checkout)")
            return
        assert args.bop_python and scripts is not None
        bop = [min(run_bop(args.bop_python, scripts, tmp / f"bop-{k}", args.renderer)
                   for _ in range(args.repeat)) for k in ("first", "all")]
        b_steady, b_e2e = _rates(*bop, n)
        print(f"bop_toolkit calc_gt_masks + calc_gt_info ({args.renderer}): {b_steady:6.1f} "
              f"frames/s steady, {b_e2e:5.1f} end to end ({bop[1]:.2f} s for {n}, "
              f"{bop[0]:.2f} s for {SCENE})")
        print(f"datagen / bop_toolkit: {o_steady / b_steady:.2f}x steady (target >= 5x), "
              f"{o_e2e / b_e2e:.2f}x end to end")
        info = json.loads((tmp / "bop-all" / "ycbv" / "test" / f"{FIRST_SCENE:06d}" /
                           "scene_gt_info.json").read_text())
        print(f"(bop_toolkit wrote scene_gt_info for {len(info)} images of scene "
              f"{FIRST_SCENE}; datagen wrote {tmp / 'out'})")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
