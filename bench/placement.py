"""Placement and cameras against real captures: how many objects stand, and how far and how
high the camera is over the table, in the real YCB-Video clips and in `datagen render`.

Measured the same way on both (issue 38):

- standing: an object's up axis (its spec's `upright.up`, else the upright stable pose's,
  datagen.scene.placement.rest_poses) within 20 degrees of the table normal; per object of
  a clip (its median tilt over the frames: objects stay put in a clip), per object of a
  rendered scene;
- distance: from the camera to the centre of the objects (the mean of their frame
  origins), per frame; elevation: of the camera above the table plane seen from there;
- table share: the share of pixels within 1 cm of the table plane (bench/sim2real's
  RANSAC on the depth, 160 x 120).

The real table normal is the RANSAC plane of the depth without the labelled pixels; ours is
the support's (world z). Renders: PR scenes of the 21 YCB-Video classes (their real meshes,
YCB-Video intrinsics, the defaults otherwise), "after" with this checkout's defaults
(`placement: auto` = mixed, `camera.hold` = ycbv), "before" as earlier versions made them
(`placement: drop`, `camera.hold: uniform`, `object_share` [0.1, 0.3]). Targets: standing
within 0.15 and distance and elevation within 25 % of real.

    .venv/bin/python bench/placement.py [--scenes 12] [--views 3] [--figure PNG]
    .venv/bin/python bench/placement.py --time 2 --baseline /tmp/dg-main   # CPU s per PR image

`--time N`: `datagen render --preset pr` at the default settings (the shipped tools, 4
scenes x 5 views, 640x480) run as its own process N times from this checkout and from a
`--baseline` checkout (e.g. `git worktree add /tmp/dg-main main`), interleaved A B A B after
one warm-up run each (collision shapes and stable poses cached); CPU time (user + sys of
the process, start-up included) and wall time per image. The machine is shared: CPU time is
the number to compare.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from sim2real import table_plane

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "ycbv_real"
STANDING_DEG = 20.0
STEP = 4  # depth sampled at 160 x 120 for the table plane (as bench/sim2real.py)
#: issue 38's figures over five real YCB-Video clips (two of them are ../shared/data's)
FIVE_CLIPS = {"standing": 0.82, "distance_m": 0.92, "elevation_deg": 38.0}


def _models() -> dict:
    from datagen.paths import specs_dir
    from datagen.specs.load import load_named

    classes = (REAL / "classes.txt").read_text().split()
    return load_named(specs_dir(), classes, [REAL / "models"])


def _camera_stats(centre_cam: np.ndarray, normal_cam: np.ndarray) -> tuple[float, float]:
    """(distance m, elevation deg) of the camera seen from the objects' centre, given in
    the camera frame, above the plane with unit normal `normal_cam` (towards the camera)."""
    d = float(np.linalg.norm(centre_cam))
    return d, float(np.degrees(np.arcsin(np.clip(normal_cam @ (-centre_cam) / d, -1, 1))))


def _table_share(depth: np.ndarray, K: np.ndarray, plane: np.ndarray | None) -> float:
    if plane is None:
        return 0.0
    d = depth[STEP // 2::STEP, STEP // 2::STEP]
    v, u = np.indices(d.shape, dtype=np.float64) * STEP + STEP // 2
    p = np.stack([(u - K[0, 2]) / K[0, 0] * d, (v - K[1, 2]) / K[1, 1] * d, d], -1)
    return float(((d > 0) & (np.abs(p @ plane[:3] + plane[3]) < 0.01)).mean())


def real_clips(models: dict) -> list[dict]:
    """Per clip: standing per object, per-frame distances, elevations and table shares."""
    from scipy.io import loadmat

    from datagen.scene.placement import rest_poses

    classes = (REAL / "classes.txt").read_text().split()
    out = []
    for clip in sorted(p for p in (REAL / "data").iterdir() if p.is_dir()):
        tilts: dict[str, list[float]] = {}
        dist, elev, share = [], [], []
        rng = np.random.default_rng(0)
        for meta_path in sorted(clip.glob("*-meta.mat")):
            stem = meta_path.name[:-len("-meta.mat")]
            meta = loadmat(str(meta_path))
            K = np.asarray(meta["intrinsic_matrix"], np.float64)
            depth = cv2.imread(str(clip / f"{stem}-depth.png"), -1) / float(
                np.asarray(meta["factor_depth"]).ravel()[0])
            label = cv2.imread(str(clip / f"{stem}-label.png"), -1)
            free = np.where(label == 0, depth, 0.0)[STEP // 2::STEP, STEP // 2::STEP]
            plane = table_plane(free, K, rng)
            if plane is None:
                continue
            poses = np.asarray(meta["poses"], np.float64)
            names = [classes[int(c) - 1] for c in np.asarray(meta["cls_indexes"]).ravel()]
            for k, name in enumerate(names):
                R = poses[:3, :3, k]
                # the table normal as world z: R_world_obj = R_table_cam @ R_cam_obj
                tilts.setdefault(name, []).append(
                    rest_poses(models[name]).tilt_deg(_table_from(plane[:3]) @ R))
            d, e = _camera_stats(poses[:3, 3, :].mean(axis=1), plane[:3])
            dist.append(d)
            elev.append(e)
            share.append(_table_share(depth, K, plane))
        standing = {n: bool(np.median(t) <= STANDING_DEG) for n, t in tilts.items()}
        out.append({"name": f"real {clip.name}", "standing": standing, "distance": dist,
                    "elevation": elev, "table_share": share})
    return out


def _table_from(normal_cam: np.ndarray) -> np.ndarray:
    """A rotation taking the camera frame to one whose z is `normal_cam`."""
    z = normal_cam / np.linalg.norm(normal_cam)
    x = np.cross([0.0, 1.0, 0.0], z)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-6 else np.array([1.0, 0, 0])
    return np.stack([x, np.cross(z, x), z])


def render_set(name: str, overrides: dict, scenes: int, views: int) -> Path:
    from datagen.jobs.render import run_render
    from datagen.scene.config import RenderConfig

    classes = (REAL / "classes.txt").read_text().split()
    raw = {"preset": "pr", "camera_model": "ycbv", "objects": classes,
           "models": [str(REAL / "models")], "scenes": scenes, "views": views,
           "formats": ["bop"], **overrides}
    cfg = RenderConfig.model_validate(raw)
    out = ROOT / "outputs" / "bench-placement" / name
    t = time.perf_counter()
    run_render(cfg, out, seed=11, workers=2, resume=out.exists())
    print(f"{name}: {scenes * views} images in {time.perf_counter() - t:.0f} s -> {out}",
          flush=True)
    return out


def rendered(out: Path, name: str) -> dict:
    """The same statistics of a render, from its BOP files (object poses in the camera, the
    world-to-camera rotation: the table normal is world z) and dataset.json (tilts)."""
    man = json.loads((out / "dataset.json").read_text())
    standing = [r["tilt_deg"] <= STANDING_DEG for sc in man["scenes"]["scenes"]
                for r in sc["rest"]]
    dist, elev, share = [], [], []
    rng = np.random.default_rng(0)
    for path in sorted(out.glob("*/*/scene_camera.json")):  # <split>/<scene>/
        scene = path.parent
        cams = json.loads(path.read_text())
        gts = json.loads((scene / "scene_gt.json").read_text())
        for im, cam in cams.items():
            centre = np.mean([np.asarray(g["cam_t_m2c"]) / 1000 for g in gts[im]], axis=0)
            normal = np.asarray(cam["cam_R_w2c"]).reshape(3, 3) @ [0.0, 0.0, 1.0]
            d, e = _camera_stats(centre, normal)
            dist.append(d)
            elev.append(e)
            K = np.asarray(cam["cam_K"]).reshape(3, 3)
            depth = cv2.imread(str(scene / "depth" / f"{int(im):06d}.png"), -1) * (
                cam["depth_scale"] / 1000.0)
            share.append(_table_share(depth, K, table_plane(
                depth[STEP // 2::STEP, STEP // 2::STEP], K, rng)))
    return {"name": name, "standing": dict(enumerate(standing)), "distance": dist,
            "elevation": elev, "table_share": share}


def _row(s: dict) -> tuple[float, float, float, float, int]:
    st = list(s["standing"].values())
    return (float(np.mean(st)), float(np.median(s["distance"])),
            float(np.median(s["elevation"])),
            float(np.mean(s["table_share"])) if s["table_share"] else float("nan"), len(st))


def report(sets: list[dict]) -> None:
    print(f"{'':28s} {'standing':>9s} {'objects':>8s} {'distance m':>11s} "
          f"{'elevation':>10s} {'table share':>12s}")
    reals = [s for s in sets if s["name"].startswith("real")]
    pooled = {"name": "real (clips pooled)",
              "standing": {f"{s['name']}/{k}": v for s in reals
                           for k, v in s["standing"].items()},
              **{k: sum((s[k] for s in reals), []) for k in ("distance", "elevation",
                                                              "table_share")}}
    for s in [*reals, pooled, *[s for s in sets if not s["name"].startswith("real")]]:
        st, d, e, t, n = _row(s)
        print(f"{s['name']:28s} {st:9.2f} {n:8d} {d:11.3f} {e:10.1f} {t:12.2f}")
    f = FIVE_CLIPS
    print(f"{'issue 38, five real clips':28s} {f['standing']:9.2f} {'':8s} "
          f"{f['distance_m']:11.3f} {f['elevation_deg']:10.1f}")
    ref = _row(pooled)
    for s in sets:
        if s["name"].startswith("real"):
            continue
        st, d, e, _, _ = _row(s)
        for what, real in (("the shared clips", ref[:3]),
                           ("five clips", (f["standing"], f["distance_m"],
                                           f["elevation_deg"]))):
            ok = (abs(st - real[0]) <= 0.15, abs(d / real[1] - 1) <= 0.25,
                  abs(e / real[2] - 1) <= 0.25)
            print(f"{s['name']} vs {what}: standing {st - real[0]:+.2f} "
                  f"({'ok' if ok[0] else 'MISS'}), distance {d / real[1] - 1:+.0%} "
                  f"({'ok' if ok[1] else 'MISS'}), elevation {e / real[2] - 1:+.0%} "
                  f"({'ok' if ok[2] else 'MISS'})")


def _timed(code: Path, out: Path, args: list[str]) -> tuple[float, float]:
    """(wall s, CPU s of the process) of `python -m datagen render` from `code`."""
    shutil.rmtree(out, ignore_errors=True)
    env = {**os.environ, "PYTHONPATH": str(code)}
    t = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "datagen", "render", *args, "--out",
                             str(out)], env=env, cwd=str(code), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    _, status, ru = os.wait4(proc.pid, 0)
    if status != 0:
        raise SystemExit(f"render from {code} failed (status {status})")
    return time.perf_counter() - t, ru.ru_utime + ru.ru_stime


def timing(baseline: Path, repeat: int) -> None:
    args = ["--preset", "pr", "--scenes", "4", "--views", "5"]
    images = 20
    tmp = ROOT / "outputs" / "bench-placement" / "time"
    runs: dict[str, list[tuple[float, float]]] = {"baseline": [], "this": []}
    codes = {"baseline": baseline.resolve(), "this": ROOT}
    for name, code in codes.items():  # warm-up: caches of collision shapes, stable poses
        _timed(code, tmp / name, args)
    for _ in range(repeat):
        for name, code in codes.items():
            runs[name].append(_timed(code, tmp / name, args))
    load = os.getloadavg()[0]
    print(f"datagen render {' '.join(args)} ({images} images), load average {load:.1f}")
    for name, r in runs.items():
        wall = [w / images for w, _ in r]
        cpu = [c / images for _, c in r]
        print(f"{name:9s} ({codes[name]}): CPU {np.median(cpu):.2f} s/image "
              f"({', '.join(f'{c:.2f}' for c in cpu)}), wall {np.median(wall):.2f} s/image")
    b, t = (np.median([c for _, c in runs[k]]) for k in ("baseline", "this"))
    print(f"this / baseline CPU time: {t / b:.2f}x")


def figure(path: Path, before: Path, after: Path, rows: int = 2) -> None:
    """A real frame of each clip | a view of a "before" scene | the same scene after."""
    from datagen.viz import grid

    clips = sorted(p for p in (REAL / "data").iterdir() if p.is_dir())
    tiles = []
    for k in range(rows):
        real = cv2.imread(str(sorted(clips[k % len(clips)].glob("*-color.png"))[0]))
        ours = [cv2.imread(str(sorted(out.glob(f"*/{k:06d}/rgb/000000.*"))[0]))
                for out in (before, after)]
        tiles += [cv2.resize(t, (320, 240), interpolation=cv2.INTER_AREA)
                  for t in (real, *ours)]
    for k, title in enumerate(["real YCB-Video", "before: drop", "after: mixed, ycbv hold"]):
        cv2.putText(tiles[k], title, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2)
    cv2.imwrite(str(path), grid(tiles, 3))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=12)
    ap.add_argument("--views", type=int, default=3)
    ap.add_argument("--time", type=int, default=0, metavar="N")
    ap.add_argument("--baseline", type=Path)
    ap.add_argument("--figure", type=Path, help="real frames | before | after (PNG)")
    args = ap.parse_args(argv)
    if args.time:
        if args.baseline is None:
            ap.error("--time needs --baseline DIR (a checkout to compare with)")
        timing(args.baseline, args.time)
        return 0
    if not REAL.is_dir():
        print(f"needs {REAL}")
        return 1
    models = _models()
    before = render_set("before", {"placement": "drop", "camera": {"hold": "uniform"},
                                   "object_share": [0.1, 0.3]}, args.scenes, args.views)
    after = render_set("after", {}, args.scenes, args.views)
    report([*real_clips(models), rendered(before, "ours before (drop, uniform)"),
            rendered(after, "ours after (mixed, ycbv hold)")])
    if args.figure:
        figure(args.figure, before, after)
    return 0


if __name__ == "__main__":
    sys.exit(main())
