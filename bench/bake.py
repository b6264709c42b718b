"""Benchmark `bake-textures` on real YCB-Video clips: bake each clip from frames 1-10, score
on the held-out frames 11-20.

    .venv/bin/python bench/bake.py [--clips DIR ...] [--bake 1-10] [--score 11-20]
                                   [--resolution 2048] [--controls]

Scoring (written apart from the baker: the baked OBJ read back with trimesh, ray cast with
open3d): each model at its GT pose with the frame's K (pixel centres at integer image
coordinates), the baked texture looked up at every visible object pixel (the dataset's label
image ∧ a ray hit of that object) and compared with the real pixel, after one least-squares
gain per channel per frame (exposure):

- dE: median colour error, CIE76 in Lab, per object and pooled, beside the best flat colour
  (the object's mean colour over the baking frames, gained the same way);
- corr: correlation of band-pass images (difference of Gaussians, sigma 1.5 and 6 px; the
  prediction pasted into the real frame) inside the label mask eroded by 4 px; flat ~ 0;
- cover: share of object pixels whose texel was observed (the `_observed.png` sidecar).

Targets, pooled per clip: dE <= 10 and <= 0.35 x flat, corr >= 0.85, cover >= 0.80; per
object: dE <= 16, corr >= 0.75, cover >= 0.60. `--controls` also bakes with every pose moved
2 mm and scores the texture blurred by 8 texels: both must fail (the bench can tell).
Prints the bake's CPU time (process time: all its threads) and wall time.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from datagen.bake.uvmap import sample_texture

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "ycbv_real"
TARGETS = {"pooled": (10.0, 0.35, 0.85, 0.80), "object": (16.0, 0.75, 0.60)}


def frames_of(text: str) -> list[int]:
    a, b = (int(v) for v in text.split("-"))
    return list(range(a, b + 1))


def read_frame(clip: Path, n: int, classes: list[str]) -> dict:
    from scipy.io import loadmat

    base = clip / f"{n:06d}"
    meta = loadmat(f"{base}-meta.mat")
    rgb = cv2.imread(f"{base}-color.png", cv2.IMREAD_COLOR)[..., ::-1].astype(np.float32)
    label = cv2.imread(f"{base}-label.png", cv2.IMREAD_UNCHANGED)
    if label.ndim == 3:
        label = label[..., 0]
    poses = {}
    for k, c in enumerate(np.asarray(meta["cls_indexes"]).ravel()):
        T = np.eye(4)
        T[:3] = meta["poses"][:, :, k]
        poses[classes[int(c) - 1]] = (int(c), T)
    return {"rgb": rgb, "label": label, "K": np.asarray(meta["intrinsic_matrix"], float),
            "poses": poses}


def load_baked(folder: Path, name: str) -> dict | None:
    import trimesh

    p = folder / name / "textured_simple.obj"
    if not p.is_file():
        return None
    m = trimesh.load(str(p), force="mesh", process=False)
    img = np.asarray(m.visual.material.image.convert("RGB"))
    obs = cv2.imread(str(p.with_name("textured_simple_observed.png")), cv2.IMREAD_UNCHANGED)
    return {"V": np.asarray(m.vertices), "F": np.asarray(m.faces), "uv": np.asarray(m.visual.uv),
            "tex": img, "obs": obs}




def cast(models: dict, poses: dict, K: np.ndarray, h: int, w: int) -> tuple:
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    names = []
    for name, (_, T) in poses.items():
        if name not in models:
            continue
        V = models[name]["V"] @ T[:3, :3].T + T[:3, 3]
        scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)),
                            o3d.core.Tensor(models[name]["F"].astype(np.uint32)))
        names.append(name)
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((h, w))], -1)
    rays = np.concatenate([np.zeros_like(d), d], -1).astype(np.float32)
    a = scene.cast_rays(o3d.core.Tensor(rays))
    gid = a["geometry_ids"].numpy().astype(np.int64)
    hit = np.isfinite(a["t_hit"].numpy())
    return names, np.where(hit, gid, -1), a["primitive_ids"].numpy(), a["primitive_uvs"].numpy()


def lab(rgb: np.ndarray) -> np.ndarray:
    x = np.clip(rgb, 0, 255).astype(np.float32).reshape(-1, 1, 3) / 255.0
    return cv2.cvtColor(x, cv2.COLOR_RGB2Lab).reshape(-1, 3)


def dog(grey: np.ndarray) -> np.ndarray:
    return cv2.GaussianBlur(grey, (0, 0), 1.5) - cv2.GaussianBlur(grey, (0, 0), 6.0)


def gain(real: np.ndarray, pred: np.ndarray) -> np.ndarray:
    return (real * pred).sum(0) / np.maximum((pred * pred).sum(0), 1e-9)


def score(clip: Path, baked: Path, bake: list[int], held: list[int], blur: float = 0.0
          ) -> dict:
    classes = (clip.parents[1] / "classes.txt").read_text().split()
    frames = {n: read_frame(clip, n, classes) for n in [*bake, *held]}
    names = sorted({nm for n in held for nm in frames[n]["poses"]})
    models = {nm: m for nm in names if (m := load_baked(baked, nm)) is not None}
    if blur:
        for m in models.values():
            m["tex"] = cv2.blur(m["tex"], (int(blur), int(blur)))
    flat = {}
    for nm in names:  # the best flat colour: the mean over the baking frames' label pixels
        px = [frames[n]["rgb"][frames[n]["label"] == frames[n]["poses"][nm][0]]
              for n in bake if nm in frames[n]["poses"]]
        flat[nm] = np.concatenate(px).mean(0)
    acc: dict[str, dict[str, list]] = {nm: {k: [] for k in ("de", "def", "br", "bp", "bf", "cov")}
                                       for nm in names}
    for n in held:
        fr = frames[n]
        h, w = fr["label"].shape
        order, gid, prim, buv = cast(models, fr["poses"], fr["K"], h, w)
        pred = fr["rgb"].copy()
        predf = fr["rgb"].copy()
        masks, covs = {}, {}
        for g, nm in enumerate(order):
            m = (gid == g) & (fr["label"] == fr["poses"][nm][0])
            if m.sum() < 50:
                continue
            M = models[nm]
            f = M["F"][prim[m]]
            ab = buv[m]
            wts = np.stack([1 - ab[:, 0] - ab[:, 1], ab[:, 0], ab[:, 1]], 1)
            uv = np.einsum("nk,nkj->nj", wts, M["uv"][f])
            pred[m] = sample_texture(M["tex"], uv).astype(np.float32)
            covs[nm] = sample_texture(M["obs"], uv, nearest=True) > 0
            predf[m] = flat[nm]
            masks[nm] = m
        if not masks:
            continue
        allm = np.any(list(masks.values()), axis=0)
        gb = gain(fr["rgb"][allm], pred[allm])
        gf = gain(fr["rgb"][allm], predf[allm])
        pred[allm] *= gb
        predf[allm] *= gf
        grey = {k: dog(cv2.cvtColor(np.clip(im, 0, 255).astype(np.float32),
                                    cv2.COLOR_RGB2GRAY))
                for k, im in (("real", fr["rgb"]), ("bake", pred), ("flat", predf))}
        for nm, m in masks.items():
            real = fr["rgb"][m]
            acc[nm]["de"].append(np.linalg.norm(lab(real) - lab(pred[m]), axis=1))
            acc[nm]["def"].append(np.linalg.norm(lab(real) - lab(predf[m]), axis=1))
            inner = cv2.erode(m.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
            acc[nm]["br"].append(grey["real"][inner])
            acc[nm]["bp"].append(grey["bake"][inner])
            acc[nm]["bf"].append(grey["flat"][inner])
            acc[nm]["cov"].append(covs[nm])
    return summarise(acc)


def corr(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 10 or np.std(b) < 1e-6:
        return 0.0
    return float(np.corrcoef(a, b)[0, 1])


def summarise(acc: dict) -> dict:
    rows = {}
    pooled: dict[str, list] = {k: [] for k in ("de", "def", "br", "bp", "bf", "cov")}
    for nm, a in acc.items():
        if not a["de"]:
            continue
        c = {k: np.concatenate(v) for k, v in a.items()}
        for k in pooled:
            pooled[k].append(c[k])
        rows[nm] = row(c)
    rows["pooled"] = row({k: np.concatenate(v) for k, v in pooled.items()})
    return rows


def row(c: dict) -> dict:
    return {"de": float(np.median(c["de"])), "de_flat": float(np.median(c["def"])),
            "corr": corr(c["br"], c["bp"]), "corr_flat": corr(c["br"], c["bf"]),
            "cover": float(c["cov"].mean()), "pixels": int(len(c["de"]))}


def passes(name: str, r: dict) -> bool:
    if name == "pooled":
        de, ratio, co, cov = TARGETS["pooled"]
        return r["de"] <= de and r["de"] <= ratio * r["de_flat"] and r["corr"] >= co and \
            r["cover"] >= cov
    de, co, cov = TARGETS["object"]
    return r["de"] <= de and r["corr"] >= co and r["cover"] >= cov


def run_bake(clip: Path, out: Path, bake: str, res: int) -> tuple[float, float]:
    from datagen.jobs.bake_textures import BakeTexturesConfig, run_bake_textures

    t0, c0 = time.perf_counter(), time.process_time()
    run_bake_textures(BakeTexturesConfig(source=str(clip), models=str(clip.parents[1] / "models"),
                                         frames=bake, resolution=res), out)
    return time.process_time() - c0, time.perf_counter() - t0


def shifted_clip(clip: Path, tmp: Path, bake: list[int], mm: float, seed: int = 0) -> Path:
    """A copy of the clip's baking frames (links) whose poses are moved `mm` in a random
    direction per object (one draw per object, the same in every frame)."""
    import os

    from scipy.io import loadmat, savemat

    root = tmp / "shifted"
    d = root / "data" / clip.name
    d.mkdir(parents=True)
    os.symlink(clip.parents[1] / "models", root / "models")
    os.symlink(clip.parents[1] / "classes.txt", root / "classes.txt")
    rng = np.random.default_rng(seed)
    step = {c: v / np.linalg.norm(v) * mm / 1000 for c, v in
            ((c, rng.normal(size=3)) for c in range(1, 22))}
    for n in bake:
        for suf in ("color.png", "depth.png", "label.png", "box.txt"):
            src = clip / f"{n:06d}-{suf}"
            if src.exists():
                os.symlink(src, d / src.name)
        meta = loadmat(str(clip / f"{n:06d}-meta.mat"))
        meta = {k: v for k, v in meta.items() if not k.startswith("__")}
        for k, c in enumerate(np.asarray(meta["cls_indexes"]).ravel()):
            meta["poses"][:, 3, k] += step[int(c)]
        savemat(str(d / f"{n:06d}-meta.mat"), meta)
    return d


def table(title: str, rows: dict) -> None:
    sys.stdout.flush()
    print(f"\n{title}")
    print(f"{'object':24s} {'dE flat':>8s} {'dE baked':>8s} {'ratio':>6s} {'corr flat':>9s} "
          f"{'corr':>6s} {'cover':>6s} {'pixels':>7s}  pass")
    for nm, r in rows.items():
        print(f"{nm:24s} {r['de_flat']:8.1f} {r['de']:8.1f} {r['de'] / r['de_flat']:6.2f} "
              f"{r['corr_flat']:9.2f} {r['corr']:6.2f} {r['cover']:6.2f} {r['pixels']:7d}  "
              f"{'yes' if passes(nm, r) else 'NO'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clips", nargs="*", type=Path, default=None)
    ap.add_argument("--bake", default="1-10")
    ap.add_argument("--score", default="11-20")
    ap.add_argument("--resolution", type=int, default=2048)
    ap.add_argument("--controls", action="store_true")
    ap.add_argument("--keep", type=Path, default=None,
                    help="Keep each clip's baked models in KEEP/<clip> (to look at, render)")
    a = ap.parse_args()
    clips = a.clips or sorted((REAL / "data").glob("[0-9]*"))
    if not clips:
        sys.exit(f"no clips (looked in {REAL / 'data'})")
    bake, held = frames_of(a.bake), frames_of(a.score)
    ok = True
    for clip in clips:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "baked"
            cpu, wall = run_bake(clip, out, a.bake, a.resolution)
            rows = score(clip, out, bake, held)
            if a.keep is not None:
                import shutil

                shutil.copytree(out, a.keep / clip.name, dirs_exist_ok=True)
            table(f"{clip.name}: baked from {a.bake} at {a.resolution}², scored on {a.score} "
                  f"(bake: {cpu:.1f} s CPU, {wall:.1f} s wall)", rows)
            ok &= all(passes(k, r) for k, r in rows.items())
            if a.controls:
                blurred = score(clip, out, bake, held, blur=8)
                table(f"{clip.name} control: texture blurred by 8 texels (must fail)", blurred)
                moved = shifted_clip(clip, Path(tmp), bake, 2.0)
                out2 = Path(tmp) / "baked2"
                run_bake(moved, out2, a.bake, a.resolution)
                table(f"{clip.name} control: baked with poses moved 2 mm (must fail)",
                      score(clip, out2, bake, held))
    print(f"\nall targets met: {'yes' if ok else 'NO'}", flush=True)


if __name__ == "__main__":
    main()
