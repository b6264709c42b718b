"""Sim-to-real: does a network trained only on `datagen render` output find objects in real
depth?

1. Renders a training set of the 21 YCB-Video classes (real meshes from
   ../shared/data/ycbv_real/models, YCB-Video intrinsics, 0.5-1.2 m, 4-8 objects, PR) with
   `--set key=value` overrides of the render config (cached under outputs/sim2real/).
2. Trains a small U-Net (4 levels, 16-64 channels) for `--steps` steps per seed on 160x120
   inputs: depth, valid-depth mask and height above the RANSAC table plane (option
   `--rgb`: the colour image too), object vs background.
3. Scores it on the real clips in ../shared/data/ycbv_real/data (Asus Xtion depth, the
   dataset's label images): IoU per clip, next to the no-learning height rule ("valid
   depth and more than 2 cm above the table plane") and the IoU on held-out synthetic
   frames. Prints mean +- std over seeds.

    pip install -e .[sim2real]            # torch, for this bench only
    .venv/bin/python bench/sim2real.py --seeds 2
    .venv/bin/python bench/sim2real.py --set clutter_per_scene=[0,0] --set furniture=false
    .venv/bin/python bench/sim2real.py --set depth_noise=xtion --figure docs/images/x.png

About 3 minutes of rendering (once per config) and 3 minutes of training per seed on two
cores.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "ycbv_real"
STEP = 4  # 640x480 -> 160x120: every 4th pixel (the same sampling for real and synthetic)
HEIGHT_RULE = 0.02  # m above the table plane
BASE = {"preset": "pr", "camera_model": "ycbv", "objects_per_scene": [4, 8],
        "camera": {"distance": [0.5, 1.2], "pitch_deg": [25, 70]},
        "formats": ["coco", "bop"], "image_format": "jpg"}


# --- data --------------------------------------------------------------------------------

def _pixel_grid(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.indices(shape, dtype=np.float64)
    return u * STEP + STEP // 2, v * STEP + STEP // 2


def table_plane(depth: np.ndarray, K: np.ndarray, rng: np.random.Generator,
                trials: int = 400, tol: float = 0.01) -> np.ndarray | None:
    """The dominant plane (n, d), n . p + d = 0, n towards the camera, by RANSAC over the
    valid pixels of a 160x120 depth image (pixel (i, j) is full-resolution pixel
    (4j + 2, 4i + 2)), refined by least squares on its inliers."""
    u, v = _pixel_grid(depth.shape)
    ok = depth > 0
    if ok.sum() < 50:
        return None
    z = depth[ok]
    pts = np.stack([(u[ok] - K[0, 2]) / K[0, 0] * z, (v[ok] - K[1, 2]) / K[1, 1] * z, z], 1)
    idx = rng.integers(0, len(pts), (trials, 3))
    a, b, c = pts[idx[:, 0]], pts[idx[:, 1]], pts[idx[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    good = norm > 1e-9
    n, a = n[good] / norm[good, None], a[good]
    d = -(n * a).sum(1)
    counts = [(np.abs(pts @ n[k] + d[k]) < tol).sum() for k in range(len(n))]
    k = int(np.argmax(counts))
    inl = pts[np.abs(pts @ n[k] + d[k]) < tol]
    centre = inl.mean(0)
    normal = np.linalg.svd(inl - centre, full_matrices=False)[2][2]
    if normal @ centre > 0:  # the camera (origin) on the positive side
        normal = -normal
    return np.append(normal, -normal @ centre)


def features(depth: np.ndarray, K: np.ndarray, rgb: np.ndarray | None,
             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Network input (C, H, W) float32 at 160x120 and the height map (m, nan where no
    depth) from a full-resolution depth image (m)."""
    d = depth[STEP // 2::STEP, STEP // 2::STEP]
    ok = d > 0
    height = np.full(d.shape, np.nan)
    plane = table_plane(d, K, rng)
    if plane is not None:
        u, v = _pixel_grid(d.shape)
        p = np.stack([(u - K[0, 2]) / K[0, 0] * d, (v - K[1, 2]) / K[1, 1] * d, d], -1)
        height = np.where(ok, p @ plane[:3] + plane[3], np.nan)
    chans = [np.where(ok, d / 2.0, 0), ok.astype(np.float64),
             np.where(ok, np.clip(np.nan_to_num(height), -0.2, 0.5) * 5, 0)]
    if rgb is not None:
        small = cv2.resize(rgb, (d.shape[1], d.shape[0]), interpolation=cv2.INTER_AREA)
        chans += list(np.moveaxis(small.astype(np.float64) / 255.0 - 0.5, -1, 0))
    return np.stack(chans).astype(np.float32), height


def synthetic_frames(out: Path, rgb: bool):  # noqa: ANN201 - yields (scene, x, mask, height)
    from pycocotools import mask as mask_util

    coco = json.loads((out / "coco" / "objects.json").read_text())
    anns: dict[int, list] = {}
    for a in coco["annotations"]:
        anns.setdefault(a["image_id"], []).append(a)
    cams: dict[Path, dict] = {}
    rng = np.random.default_rng(0)
    for im in coco["images"]:
        path = out / im["file_name"]
        scene = path.parent.parent
        if scene not in cams:
            cams[scene] = json.loads((scene / "scene_camera.json").read_text())
        cam = cams[scene][str(im["im_id"])]
        K = np.asarray(cam["cam_K"]).reshape(3, 3)
        depth = cv2.imread(str(scene / "depth" / f"{path.stem}.png"), -1) * (
            cam["depth_scale"] / 1000.0)
        colour = cv2.imread(str(path))[..., ::-1] if rgb else None
        mask = np.zeros((im["height"], im["width"]), bool)
        for a in anns.get(im["id"], []):
            mask |= mask_util.decode(a["segmentation"]).astype(bool)
        x, h = features(depth, K, colour, rng)
        yield scene.name, x, mask[STEP // 2::STEP, STEP // 2::STEP], h


def real_frames(clip: Path, rgb: bool):  # noqa: ANN201 - yields (x, mask, height, colour)
    from scipy.io import loadmat

    rng = np.random.default_rng(0)
    for f in sorted(clip.glob("*-depth.png")):
        stem = f.name[:-len("-depth.png")]
        meta = loadmat(str(clip / f"{stem}-meta.mat"))
        K = np.asarray(meta["intrinsic_matrix"], np.float64)
        depth = cv2.imread(str(f), -1) / float(np.asarray(meta["factor_depth"]).ravel()[0])
        colour = cv2.imread(str(clip / f"{stem}-color.png"))[..., ::-1]
        label = cv2.imread(str(clip / f"{stem}-label.png"), -1)
        x, h = features(depth, K, colour if rgb else None, rng)
        yield x, (label > 0)[STEP // 2::STEP, STEP // 2::STEP], h, colour


# --- the network ---------------------------------------------------------------------------

def unet(in_ch: int):  # noqa: ANN201 - torch.nn.Module
    import torch
    from torch import nn

    def block(a: int, b: int) -> nn.Sequential:
        return nn.Sequential(nn.Conv2d(a, b, 3, padding=1), nn.BatchNorm2d(b), nn.ReLU(True),
                             nn.Conv2d(b, b, 3, padding=1), nn.BatchNorm2d(b), nn.ReLU(True))

    class UNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            ch = (16, 32, 48, 64)
            self.down = nn.ModuleList([block(in_ch, ch[0]), block(ch[0], ch[1]),
                                       block(ch[1], ch[2]), block(ch[2], ch[3])])
            self.up = nn.ModuleList([block(ch[3] + ch[2], ch[2]), block(ch[2] + ch[1], ch[1]),
                                     block(ch[1] + ch[0], ch[0])])
            self.head = nn.Conv2d(ch[0], 1, 1)

        def forward(self, x):  # noqa: ANN001, ANN202
            skips = []
            for k, b in enumerate(self.down):
                x = b(x if k == 0 else nn.functional.max_pool2d(x, 2))
                skips.append(x)
            for b, s in zip(self.up, reversed(skips[:-1]), strict=True):
                x = nn.functional.interpolate(x, size=s.shape[-2:], mode="bilinear",
                                              align_corners=False)
                x = b(torch.cat([x, s], 1))
            return self.head(x)[:, 0]

    return UNet()


def train(x: np.ndarray, y: np.ndarray, seed: int, steps: int, batch: int = 8):  # noqa: ANN201
    import torch

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = unet(x.shape[1])
    opt = torch.optim.Adam(net.parameters(), lr=2e-3)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=3e-3, total_steps=steps)
    xt, yt = torch.from_numpy(x), torch.from_numpy(y.astype(np.float32))
    net.train()
    for _ in range(steps):
        idx = torch.from_numpy(rng.integers(0, len(x), batch))
        xb, yb = xt[idx], yt[idx]
        if rng.random() < 0.5:
            xb, yb = xb.flip(-1), yb.flip(-1)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(net(xb), yb)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    net.eval()
    return net


def predict(net, x: np.ndarray) -> np.ndarray:  # noqa: ANN001
    import torch

    with torch.no_grad():
        return np.concatenate([net(torch.from_numpy(x[k:k + 16])).numpy() > 0
                               for k in range(0, len(x), 16)])


def iou(pred: np.ndarray, truth: np.ndarray) -> float:
    return float((pred & truth).sum() / max((pred | truth).sum(), 1))


# --- the run --------------------------------------------------------------------------------

def render_set(overrides: dict, frames: int, views: int) -> Path:
    from datagen.jobs.render import run_render
    from datagen.scene.config import RenderConfig

    models = REAL / "models"
    classes = (REAL / "classes.txt").read_text().split()
    raw = {**BASE, "objects": classes, "models": [str(models)],
           "scenes": -(-frames // views), "views": views, **overrides}
    if "camera" in overrides:
        raw["camera"] = {**BASE["camera"], **overrides["camera"]}
    cfg = RenderConfig.model_validate(raw)
    key = hashlib.sha256(json.dumps(cfg.model_dump(mode="json"), sort_keys=True).encode()
                         ).hexdigest()[:12]
    out = ROOT / "outputs" / "sim2real" / key
    if not (out / "dataset.json").exists():
        t = time.perf_counter()
        run_render(cfg, out, seed=7, workers=2, resume=out.exists())
        print(f"rendered {cfg.scenes * cfg.views} frames in {time.perf_counter() - t:.0f} s "
              f"-> {out}", flush=True)
    return out


def figure(path: Path, shown: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> None:
    """Real frames: colour image, predicted objects green, false positives red, misses
    blue."""
    tiles = []
    for colour, pred, truth in shown:
        img = cv2.resize(colour, (pred.shape[1] * 2, pred.shape[0] * 2),
                         interpolation=cv2.INTER_AREA).astype(np.float64)
        big = [cv2.resize(m.astype(np.uint8), (img.shape[1], img.shape[0]),
                          interpolation=cv2.INTER_NEAREST) > 0 for m in (pred, truth)]
        p, t = big
        for m, c in ((p & t, (0, 200, 0)), (p & ~t, (230, 0, 0)), (~p & t, (0, 60, 255))):
            img[m] = 0.45 * img[m] + 0.55 * np.array(c)
        tiles.append(img.astype(np.uint8))
    rows = [np.concatenate(tiles[k:k + 4], 1) for k in range(0, len(tiles), 4)]
    cv2.imwrite(str(path), np.concatenate(rows, 0)[..., ::-1])


def _stats(values: list[float]) -> str:
    return f"{np.mean(values):.3f} +- {np.std(values):.3f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=170)
    ap.add_argument("--views", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--steps", type=int, default=260,
                    help="training steps (batch 8) per seed: about 3 minutes on 2 cores")
    ap.add_argument("--rgb", action="store_true", help="colour as input too")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="render config override (YAML value), repeatable")
    ap.add_argument("--figure", type=Path, help="PNG of real predictions (first seed)")
    ap.add_argument("--json", type=Path, help="write the numbers here")
    args = ap.parse_args(argv)
    if not (REAL / "data").is_dir():
        print(f"needs the real clips in {REAL}", file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(2)
    overrides = {}
    for s in args.set:
        k, _, v = s.partition("=")
        overrides[k] = yaml.safe_load(v)
    out = render_set(overrides, args.frames, args.views)
    syn = list(synthetic_frames(out, args.rgb))
    scenes = sorted({s for s, *_ in syn})
    held = set(scenes[-max(1, len(scenes) // 7):])
    xs = np.stack([x for s, x, _, _ in syn if s not in held])
    ys = np.stack([m for s, _, m, _ in syn if s not in held])
    xh = np.stack([x for s, x, _, _ in syn if s in held])
    yh = np.stack([m for s, _, m, _ in syn if s in held])
    share = float(np.mean([m.mean() for _, _, m, _ in syn]))
    holes = float(np.mean([(x[1] == 0).mean() for _, x, _, _ in syn]))
    clips = {c.name: list(real_frames(c, args.rgb)) for c in sorted((REAL / "data").iterdir())
             if c.is_dir()}
    rule = {}
    for name, fr in clips.items():
        pred = np.stack([np.nan_to_num(h, nan=-1) > HEIGHT_RULE for _, _, h, _ in fr])
        rule[name] = iou(pred, np.stack([m for _, m, _, _ in fr]))
    real_share = float(np.mean([m.mean() for fr in clips.values() for _, m, _, _ in fr]))
    real_holes = float(np.mean([(x[1] == 0).mean() for fr in clips.values()
                                for x, _, _, _ in fr]))
    print(f"train {len(xs)} frames, held out {len(xh)}; object pixels {share:.1%} synthetic, "
          f"{real_share:.1%} real; missing depth {holes:.1%} synthetic, {real_holes:.1%} real",
          flush=True)
    results: dict = {"render": overrides, "out": str(out), "rule": rule, "seeds": []}
    for seed in range(args.seeds):
        t = time.perf_counter()
        net = train(xs, ys, seed, args.steps)
        per = {"held_out": iou(predict(net, xh), yh), "train_s": time.perf_counter() - t}
        for name, fr in clips.items():
            x = np.stack([f[0] for f in fr])
            truth = np.stack([f[1] for f in fr])
            pred = predict(net, x)
            per[name] = iou(pred, truth)
            if args.figure is not None and seed == 0:
                shown = getattr(main, "shown", [])
                shown += [(fr[k][3], pred[k], truth[k]) for k in (0, len(fr) // 2)]
                main.shown = shown  # type: ignore[attr-defined]
        per["real"] = float(np.mean([per[c] for c in clips]))
        results["seeds"].append(per)
        print(f"seed {seed}: real IoU {per['real']:.3f} ("
              + ", ".join(f"{c} {per[c]:.3f}" for c in clips)
              + f"), held-out synthetic {per['held_out']:.3f}, {per['train_s']:.0f} s",
              flush=True)
    if args.figure is not None:
        figure(args.figure, main.shown)  # type: ignore[attr-defined]
    seeds = results["seeds"]
    print(f"\nconfig {overrides or 'default'}; {args.seeds} seeds x {args.steps} steps")
    print(f"  height rule (> {HEIGHT_RULE * 100:.0f} cm):  "
          + ", ".join(f"{c} {v:.3f}" for c, v in rule.items())
          + f"; mean {np.mean(list(rule.values())):.3f}")
    for c in clips:
        print(f"  U-Net clip {c}:  {_stats([s[c] for s in seeds])}")
    print(f"  U-Net real mean:  {_stats([s['real'] for s in seeds])}")
    print(f"  held-out synthetic: {_stats([s['held_out'] for s in seeds])}")
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
