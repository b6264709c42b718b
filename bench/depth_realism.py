"""Real Asus Xtion depth next to datagen's sensor models, on the same geometry.

For every frame of ../shared/data/ycbv_real (2 clips x 20 frames, Xtion depth in 1/10000 m)
the exact depth is made from the dataset's poses: the real meshes ray-cast at the GT poses,
the table a RANSAC plane of the measured depth (where the measurement lies within 2 cm of
it). The statistics are taken on those pixels only (objects and table), for the real depth
and for `--depth-noise xtion|kinect|stereo` applied to the exact depth of the same frame
(surfaces: the colour image's luminance as albedo, the spec material's specular level):

- holes near depth edges by two definitions: (a) the share of missing depth among all pixels
  within 3 px of a jump of more than 3 % between neighbours in the exact depth, (b) the
  share among object and table pixels within 3 px (7 x 7) of a step of more than 2 % (a
  step to "no exact depth" included); holes away from edges (b's complement) and the
  share of those in blobs of 10 px or more;
- residual (measured - exact, less its 31 x 31 local mean: the dataset's pose errors of a
  few mm are smooth ramps, as the refinement of the real comparison took out) MAD at
  0.5-0.7 m and 0.9-1.2 m;
- spatial autocorrelation of the residual at 1, 4 and 8 px;
- fine noise on the table: std of the measured depth about a 9 x 9 local plane;
- lattice strength of the depth values on the disparity steps z^2/344 m (1: every value on
  a step; 0: no lattice).

    .venv/bin/python bench/depth_realism.py [--frames 20] [--models xtion,stereo]
        [--figure docs/images/depth_real_vs_xtion.png]

Pose errors of the dataset (a few mm) are in the real residuals and not in ours.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from datagen.scene import depth_noise
from datagen.scene.depth_noise import Surface

ROOT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ycbv_real"


def _mesh_scene(models: dict, names: list[str], poses: np.ndarray):  # noqa: ANN202
    import open3d as o3d
    import trimesh

    scene = o3d.t.geometry.RaycastingScene()
    for k, name in enumerate(names):
        if name not in models:
            models[name] = trimesh.load(ROOT / "models" / name / "textured_simple.obj",
                                        process=False, force="mesh")
        m = models[name]
        T = poses[:, :, k]
        v = (np.asarray(m.vertices) @ T[:3, :3].T + T[:3, 3]).astype(np.float32)
        scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(np.asarray(m.faces, np.uint32)))
    return scene


def ransac_plane(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """RANSAC plane (n, d) with n . p = d, inlier band 5 mm."""
    best, best_n = None, -1
    for _ in range(200):
        a, b, c = points[rng.choice(len(points), 3, replace=False)]
        n = np.cross(b - a, c - a)
        if np.linalg.norm(n) < 1e-9:
            continue
        n /= np.linalg.norm(n)
        d = n @ a
        k = int((np.abs(points @ n - d) < 0.005).sum())
        if k > best_n:
            best, best_n = (n, d), k
    assert best is not None
    return np.array([*best[0], best[1]])


def read_frame(meta_path: Path) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One YCB-Video frame from its `-meta.mat`: (meta, K, depth in m, class label map,
    rgb)."""
    from scipy.io import loadmat

    stem = str(meta_path)[:-len("-meta.mat")]
    meta = loadmat(meta_path)
    K = meta["intrinsic_matrix"].astype(float)
    depth = cv2.imread(stem + "-depth.png", -1).astype(np.float64) / float(
        meta["factor_depth"].ravel()[0])
    label = cv2.imread(stem + "-label.png", -1)
    rgb = cv2.imread(stem + "-color.png")[..., ::-1].copy()
    return meta, K, depth, label, rgb


def frames(limit: int):  # noqa: ANN201 - yields per-frame dicts

    classes = (ROOT / "classes.txt").read_text().split()
    models: dict = {}
    rng = np.random.default_rng(0)
    for video in sorted((ROOT / "data").iterdir()):
        for meta_path in sorted(video.glob("*-meta.mat"))[:limit]:
            meta, K, real, label, rgb = read_frame(meta_path)
            names = [classes[i - 1] for i in meta["cls_indexes"].ravel()]
            h, w = real.shape
            scene = _mesh_scene(models, names, meta["poses"])
            import open3d as o3d

            rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
                o3d.core.Tensor(K), o3d.core.Tensor(np.eye(4)), w, h)
            t = scene.cast_rays(rays)["t_hit"].numpy()
            dz = rays.numpy()[..., 5]
            obj = np.where(np.isfinite(t), t * dz, 0.0)
            # the table: a plane through the measured background
            v, u = np.indices(real.shape)
            pts = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1],
                            np.ones_like(real)], -1)
            bg = (real > 0) & (label == 0) & (obj == 0)
            sample = (pts * real[..., None])[bg][::7]
            pl = ransac_plane(sample, rng)
            with np.errstate(divide="ignore", invalid="ignore"):
                zp = pl[3] / (pts @ pl[:3])
            table = bg & (zp > 0) & (np.abs(real - zp) < 0.02)
            exact = np.where(obj > 0, obj, np.where(table | ((label == 0) & (real == 0) &
                                                             (zp > 0) & (zp < 3)), zp, 0.0))
            # elsewhere (walls, other furniture): the measured depth as geometry, holes filled
            filled = cv2.medianBlur(real.astype(np.float32), 5)
            exact = np.where(exact > 0, exact, filled)
            known = (obj > 0) | table
            yield {"K": K, "real": real, "exact": exact.astype(np.float32), "known": known,
                   "table": table, "rgb": rgb, "obj": obj > 0}


def _edges(exact: np.ndarray) -> np.ndarray:
    """Pixels within 3 px of a depth step of more than 2 % (a step to "no depth" counts)."""
    e = depth_noise.depth_edges(exact, 0.02)
    return cv2.dilate(e.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0


def jump_band(exact: np.ndarray, rel: float = 0.03, r: int = 3) -> np.ndarray:
    """Pixels within `r` px (Euclidean) of a jump of more than `rel` between 4-neighbours
    that both have an exact depth, themselves with an exact depth (definition (a) of the
    edge holes: issue 38)."""
    jump = np.zeros(exact.shape, bool)
    for axis in (0, 1):
        a = np.take(exact, range(exact.shape[axis] - 1), axis=axis)
        b = np.take(exact, range(1, exact.shape[axis]), axis=axis)
        j = (a > 0) & (b > 0) & (np.abs(a - b) > rel * np.minimum(a, b))
        if axis == 0:
            jump[:-1] |= j
            jump[1:] |= j
        else:
            jump[:, :-1] |= j
            jump[:, 1:] |= j
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return (cv2.dilate(jump.astype(np.uint8), disc) > 0) & (exact > 0)


def _high_pass(res: np.ndarray, size: int = 31) -> np.ndarray:
    """The residual minus its local mean over `size` px (NaN = no value)."""
    ok = np.isfinite(res)
    r = np.nan_to_num(res).astype(np.float32)
    cnt = cv2.boxFilter(ok.astype(np.float32), -1, (size, size), normalize=False)
    mean = cv2.boxFilter(r, -1, (size, size), normalize=False) / np.maximum(cnt, 1)
    return np.where(ok & (cnt > size), res - mean, np.nan)


def stats(fr: list[dict], key: str) -> dict:
    near = away = near_n = away_n = jump_h = jump_n = 0
    blob = blob_n = 0
    res_a: list[np.ndarray] = []
    res_b: list[np.ndarray] = []
    corr = {1: [], 4: [], 8: []}
    fine: list[float] = []
    phases: list[np.ndarray] = []
    for f in fr:
        z, ex, known = f[key], f["exact"], f["known"]
        edge = _edges(ex)
        hole = (z == 0) & known
        band = jump_band(ex)
        jump_h += int(((z == 0) & band).sum())
        jump_n += int(band.sum())
        near += int((hole & edge).sum())
        near_n += int((known & edge).sum())
        away_h = hole & ~edge
        away += int(away_h.sum())
        away_n += int((known & ~edge).sum())
        n, lab, st, _ = cv2.connectedComponentsWithStats(away_h.astype(np.uint8), 8)
        blob += int(st[1:, cv2.CC_STAT_AREA][st[1:, cv2.CC_STAT_AREA] >= 10].sum())
        blob_n += int(st[1:, cv2.CC_STAT_AREA].sum())
        ok = known & (z > 0) & ~edge
        res = np.where(ok, z - ex, np.nan)
        res[np.abs(res) > 0.02] = np.nan
        res = _high_pass(res)  # the dataset's pose errors are smooth ramps: taken out
        res_a.append(res[ok & (ex >= 0.5) & (ex <= 0.7)])
        res_b.append(res[ok & (ex >= 0.9) & (ex <= 1.2)])
        r0 = res
        for d in corr:
            a, b = r0[:, :-d], r0[:, d:]
            m = np.isfinite(a) & np.isfinite(b)
            if m.sum() > 100:
                corr[d].append(float(np.corrcoef(a[m], b[m])[0, 1]))
        tz = np.where(f["table"] & (z > 0), z, np.nan).astype(np.float32)
        valid = np.isfinite(tz)
        if valid.sum() > 2000:
            # local 9x9 plane ~ local mean of a plane = its centre value: box-filter residual
            zz = np.nan_to_num(tz)
            cnt = cv2.boxFilter(valid.astype(np.float32), -1, (9, 9), normalize=False)
            mean = cv2.boxFilter(zz, -1, (9, 9), normalize=False) / np.maximum(cnt, 1)
            full = valid & (cnt >= 81)
            fine.append(float(np.std((zz - mean)[full])))
        v = z[(z > 0) & known]
        step = v ** 2 / 344.0
        phases.append(np.exp(2j * np.pi * (v / step)))

    def mad(r: np.ndarray) -> float:
        return float(np.nanmedian(np.abs(r - np.nanmedian(r)))) if r.size else np.nan

    ra, rb = np.concatenate(res_a), np.concatenate(res_b)
    return {"holes near 3 % jumps, all (a)": jump_h / max(jump_n, 1),
            "holes near edges, known (b)": near / max(near_n, 1),
            "holes away": away / max(away_n, 1),
            "away holes in blobs >= 10 px": blob / max(blob_n, 1),
            "MAD 0.5-0.7 m (mm)": 1000 * mad(ra), "MAD 0.9-1.2 m (mm)": 1000 * mad(rb),
            "corr 1 px": float(np.mean(corr[1])), "corr 4 px": float(np.mean(corr[4])),
            "corr 8 px": float(np.mean(corr[8])),
            "table fine noise (mm)": 1000 * float(np.median(fine)) if fine else np.nan,
            "lattice strength": float(np.abs(np.concatenate(phases).mean()))}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=20, help="per clip")
    ap.add_argument("--models", default="xtion,stereo")
    ap.add_argument("--figure", type=Path, help="also write real | models | exact of a frame")
    args = ap.parse_args()
    if not ROOT.is_dir():
        raise SystemExit(f"real data not found at {ROOT}")
    fr = list(frames(args.frames))
    names = args.models.split(",")
    for k, f in enumerate(fr):
        lum = (f["rgb"].astype(np.float32) / 255) ** 2.2 @ np.array([0.2126, 0.7152, 0.0722])
        surf = Surface(lum.astype(np.float32), np.where(f["obj"], 0.1, 0.04).astype(np.float32))
        for name in names:
            f[name] = depth_noise.apply(f["exact"], f["K"], name, np.random.default_rng(k),
                                        surf, np.random.default_rng(1000)).astype(np.float64)
    if args.figure:
        f = fr[len(fr) // 2]
        keys = ["real", *names, "exact"]
        lo, hi = np.percentile(f["exact"][f["known"]], [1, 99])
        tiles = []
        for key in keys:
            d = f[key]
            v = np.where(d > 0, 255 - 255 * (d - lo) / max(hi - lo, 1e-6), 0).clip(0, 255)
            img = cv2.applyColorMap(v.astype(np.uint8), cv2.COLORMAP_VIRIDIS)
            img = np.where((d > 0)[..., None], img, 0).astype(np.uint8)
            cv2.putText(img, key if key != "real" else "real Xtion", (10, 30),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.9, (255, 255, 255), 2)
            tiles.append(img)
        cv2.imwrite(str(args.figure), cv2.resize(np.hstack(tiles), None, fx=0.5, fy=0.5,
                                                 interpolation=cv2.INTER_AREA))
    cols = {"real": stats(fr, "real"), **{n: stats(fr, n) for n in names}}
    print(f"{len(fr)} real frames; statistics on object and table pixels")
    print(f"{'':32s}" + "".join(f"{c:>10s}" for c in cols) + "   (ours / real)")
    for key in cols["real"]:
        real = cols["real"][key]
        ratio = " ".join(f"{cols[n][key] / real:5.2f}" if real else "  n/a" for n in names)
        print(f"{key:32s}" + "".join(f"{cols[c][key]:10.3f}" for c in cols) + f"   {ratio}")


if __name__ == "__main__":
    main()
