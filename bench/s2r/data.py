"""Network inputs from synthetic and real frames, and the cached runs the bench needs: the
render of a training set, `parts-from-poses` on the real clips (their affordance labels),
`bake-textures` from the real clips' first frames."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CACHE = ROOT / "outputs" / "sim2real"
STEP = 4  # 640x480 -> 160x120: every 4th pixel (the same sampling for real and synthetic)
INPUTS = ("depth", "rgb", "rgbd")
BASE = {"camera_model": "ycbv", "objects_per_scene": [4, 8],
        "camera": {"distance": [0.5, 1.2], "pitch_deg": [25, 70]},
        "depth_noise": "xtion", "formats": ["coco", "bop"], "image_format": "jpg"}


class BenchError(Exception):
    """Bad input to the bench: one line on stderr, exit code 2."""


@dataclass
class Frame:
    """One frame at 160x120: network input (C, H, W), object mask, affordance ids (0 =
    none) and height above the table plane (m, nan without depth)."""

    key: str  # synthetic: the scene; real: the frame number
    x: np.ndarray
    mask: np.ndarray
    aff: np.ndarray
    height: np.ndarray
    colour: np.ndarray | None = None  # full resolution RGB, real frames only (figures)


def frame_numbers(spec: str, what: str) -> frozenset[int]:
    """`1-10` or `1,3,5-9` (frame numbers, as bake-textures reads them)."""
    out: set[int] = set()
    for part in spec.split(","):
        a, dash, b = part.strip().partition("-")
        try:
            lo, hi = int(a), int(b if dash else a)
        except ValueError:
            raise BenchError(f"{what} {spec!r}: not a frame list like 1-10 or 1,3,5-9") from None
        if lo < 0 or hi < lo:
            raise BenchError(f"{what} {spec!r}: range {part!r} is empty or negative")
        out.update(range(lo, hi + 1))
    return frozenset(out)


# --- features -------------------------------------------------------------------------------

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


def features(depth: np.ndarray, K: np.ndarray, rgb: np.ndarray, mode: str,
             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Network input (C, H, W) float32 at 160x120 and the height map (m, nan where no
    depth; the height rule's input, whatever the mode) from full-resolution depth (m) and
    RGB. depth: depth / 2 m, valid mask, height above the table (clipped -0.2..0.5 m, x5);
    rgb: the colour image area-averaged to 160x120, / 255 - 0.5; rgbd: both."""
    d = depth[STEP // 2::STEP, STEP // 2::STEP]
    ok = d > 0
    height = np.full(d.shape, np.nan)
    plane = table_plane(d, K, rng)
    if plane is not None:
        u, v = _pixel_grid(d.shape)
        p = np.stack([(u - K[0, 2]) / K[0, 0] * d, (v - K[1, 2]) / K[1, 1] * d, d], -1)
        height = np.where(ok, p @ plane[:3] + plane[3], np.nan)
    chans: list[np.ndarray] = []
    if mode in ("depth", "rgbd"):
        chans += [np.where(ok, d / 2.0, 0), ok.astype(np.float64),
                  np.where(ok, np.clip(np.nan_to_num(height), -0.2, 0.5) * 5, 0)]
    if mode in ("rgb", "rgbd"):
        small = cv2.resize(rgb, (d.shape[1], d.shape[0]), interpolation=cv2.INTER_AREA)
        chans += list(np.moveaxis(small.astype(np.float64) / 255.0 - 0.5, -1, 0))
    return np.stack(chans).astype(np.float32), height


def _sample(img: np.ndarray) -> np.ndarray:
    return img[STEP // 2::STEP, STEP // 2::STEP]


def synthetic_frames(out: Path, mode: str, scenes: int) -> list[Frame]:
    """The frames of the first `scenes` scenes of a `render` output: inputs, object masks
    (the union of COCO's objects.json annotations) and affordance ids (affordance_label/)."""
    from pycocotools import mask as mask_util

    coco = json.loads((out / "coco" / "objects.json").read_text())
    anns: dict[int, list] = {}
    for a in coco["annotations"]:
        anns.setdefault(a["image_id"], []).append(a)
    cams: dict[Path, dict] = {}
    frames = []
    for im in coco["images"]:
        if im["scene_id"] >= scenes:
            continue
        path = out / im["file_name"]
        scene = path.parent.parent
        if scene not in cams:
            cams[scene] = json.loads((scene / "scene_camera.json").read_text())
        cam = cams[scene][str(im["im_id"])]
        K = np.asarray(cam["cam_K"]).reshape(3, 3)
        depth = cv2.imread(str(scene / "depth" / f"{path.stem}.png"), -1) * (
            cam["depth_scale"] / 1000.0)
        colour = cv2.imread(str(path))[..., ::-1]
        mask = np.zeros((im["height"], im["width"]), bool)
        for a in anns.get(im["id"], []):
            mask |= mask_util.decode(a["segmentation"]).astype(bool)
        aff = cv2.imread(str(scene / "affordance_label" / f"{path.stem}.png"), -1)
        # one stream per frame: a frame's plane does not depend on which frames came before
        x, h = features(depth, K, colour, mode, np.random.default_rng(im["id"]))
        frames.append(Frame(scene.name, x, _sample(mask), _sample(aff), h))
    return frames


def clips_of(real: Path) -> list[Path]:
    return sorted(c for c in (real / "data").iterdir() if c.is_dir())


def real_frames(clip: Path, mode: str, numbers: frozenset[int] | None,
                labels: Path | None) -> list[Frame]:
    """A YCB-Video clip's frames (those in `numbers`; all for None): inputs, the dataset's
    label image as object mask and, from a parts-from-poses output `labels`, affordance
    ids."""
    from scipy.io import loadmat

    frames = []
    for f in sorted(clip.glob("*-depth.png")):
        stem = f.name[:-len("-depth.png")]
        if numbers is not None and int(stem) not in numbers:
            continue
        meta = loadmat(str(clip / f"{stem}-meta.mat"))
        K = np.asarray(meta["intrinsic_matrix"], np.float64)
        depth = cv2.imread(str(f), -1) / float(np.asarray(meta["factor_depth"]).ravel()[0])
        colour = cv2.imread(str(clip / f"{stem}-color.png"))[..., ::-1]
        label = cv2.imread(str(clip / f"{stem}-label.png"), -1)
        if labels is not None:
            aff = _sample(cv2.imread(str(labels / "data" / clip.name /
                                         f"{stem}-affordance_label.png"), -1))
        else:
            aff = np.zeros(_sample(label).shape, np.uint8)
        x, h = features(depth, K, colour, mode, np.random.default_rng(int(stem)))
        frames.append(Frame(stem, x, _sample(label) > 0, aff, h, colour))
    return frames


# --- cached runs ----------------------------------------------------------------------------

def folder_digest(folder: Path) -> str:
    """Names, sizes and modification times of every file below `folder` (a changed or
    re-baked models folder renders anew)."""
    h = hashlib.sha256(str(folder.resolve()).encode())
    for f in sorted(folder.rglob("*")):
        if f.is_file():
            st = f.stat()
            h.update(f"{f.relative_to(folder)}:{st.st_size}:{st.st_mtime_ns}\n".encode())
    return h.hexdigest()[:12]


def textured_models(models: Path, classes: list[str]) -> list[str]:
    """The classes whose mesh (textured_simple.obj, else textured.obj) names a texture image
    (`map_Kd` in one of its `mtllib` files) that exists."""
    out = []
    for name in classes:
        obj = next((models / name / f for f in ("textured_simple.obj", "textured.obj")
                    if (models / name / f).exists()), None)
        if obj is None:
            continue
        mtls = [line.split(maxsplit=1)[1].strip() for line in
                obj.read_text(errors="replace").splitlines() if line.startswith("mtllib ")]
        for mtl in (obj.parent / m for m in mtls):
            if mtl.exists() and any(
                    (mtl.parent / line.split()[-1]).is_file()
                    for line in mtl.read_text(errors="replace").splitlines()
                    if line.strip().startswith("map_Kd") and len(line.split()) > 1):
                out.append(name)
                break
    return out


def code_digest() -> str:
    """The content of datagen's sources, its data files (render's defaults), the shipped
    meshes and part specs (their colours are the flat objects'): a render made by other
    code or specs is not reused."""
    import datagen

    h = hashlib.sha256()
    root = Path(datagen.__file__).resolve().parent
    for f in sorted([*root.rglob("*.py"), *(root / "data").rglob("*"),
                     *(root.parent / "meshes").rglob("*"),
                     *(root.parent / "part_specs").rglob("*")]):
        if f.is_file():
            h.update(f"{f.relative_to(root.parent)}\n".encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:12]


def render_set(raw: dict, seed: int = 7) -> tuple[Path, int]:
    """A `render` output for the config `raw` with `seed` (cached under outputs/sim2real/,
    keyed by the config, the seed, the models' files and datagen's code) and how many
    of its scenes to use. Scene i draws from its own streams, so the first n scenes of a
    larger render of the same config are the render of n scenes: a cached larger one
    (a full run's, for a --quick run) is used rather than rendering again."""
    from datagen.jobs.render import run_render
    from datagen.scene.config import RenderConfig

    cfg = RenderConfig.model_validate(raw)
    dump = {k: v for k, v in cfg.model_dump(mode="json").items() if k != "scenes"}
    models = "".join(folder_digest(Path(m)) for m in cfg.models)
    salt = "" if seed == 7 else f"seed {seed}"  # seed 7: the keys of earlier caches
    key = hashlib.sha256((json.dumps(dump, sort_keys=True) + models + code_digest() + salt)
                         .encode()).hexdigest()[:12]
    lock = CACHE / f"{key}.rendering"
    _wait_for(lock)  # another bench process renders this config: wait, then use its render
    done = sorted((int(d.name.rsplit("-", 1)[1]), d) for d in CACHE.glob(f"{key}-*")
                  if (d / "dataset.json").exists())
    larger = [d for n, d in done if n >= cfg.scenes]
    if larger:
        return larger[0], cfg.scenes
    out = CACHE / f"{key}-{cfg.scenes}"
    t = time.perf_counter()
    CACHE.mkdir(parents=True, exist_ok=True)
    lock.write_text(str(os.getpid()))
    try:
        run_render(cfg, out, seed=seed, workers=2, resume=out.exists())
    finally:
        lock.unlink(missing_ok=True)
    print(f"rendered {cfg.scenes * cfg.views} frames in {time.perf_counter() - t:.0f} s "
          f"-> {out}", flush=True)
    return out, cfg.scenes


def _wait_for(lock: Path, poll_s: float = 20.0) -> None:
    """Until the process whose id `lock` holds has ended (a stale lock is removed; an
    empty one is being written: looked at again a second later)."""
    empty = 0
    while lock.exists():
        try:
            os.kill(int(lock.read_text()), 0)
        except FileNotFoundError:
            return
        except ValueError:
            empty += 1
            if empty <= 3:
                time.sleep(1.0)
                continue
            lock.unlink(missing_ok=True)
            return
        except ProcessLookupError:
            lock.unlink(missing_ok=True)
            return
        time.sleep(poll_s)


def _datagen(args: list[str], what: str) -> None:
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "datagen", *args], capture_output=True,
                       text=True)
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise BenchError(f"datagen {args[0]} failed ({what}): {last}")
    print(f"datagen {args[0]}: {time.perf_counter() - t:.0f} s", flush=True)


def _cached(name: str, make) -> Path:  # noqa: ANN001 - make(tmp folder) writes it
    """A folder made once: written under a temporary name, renamed when complete. One
    process makes it (a lock file created atomically, holding its id); another bench
    process that needs it meanwhile waits and uses it (two making the same bake at once
    had failed, each finding the other's partial output)."""
    out = CACHE / name
    lock = CACHE / f"{name}.making"
    CACHE.mkdir(parents=True, exist_ok=True)
    while not out.is_dir():
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            _wait_for(lock)
            continue
        try:
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            if not out.is_dir():  # made by the process whose lock just ended
                tmp = out.with_name(out.name + ".partial")
                shutil.rmtree(tmp, ignore_errors=True)
                make(tmp)
                tmp.rename(out)
        finally:
            lock.unlink(missing_ok=True)
    return out


def affordance_labels(real: Path) -> Path:
    """`datagen parts-from-poses` on the real clips (cached): their affordance labels."""
    key = folder_digest(real / "data")
    return _cached(f"pfp-{key}", lambda tmp: _datagen(
        ["parts-from-poses", str(real), "--out", str(tmp), "--workers", "2"],
        f"on {real}"))


def bake_available() -> bool:
    r = subprocess.run([sys.executable, "-m", "datagen", "bake-textures", "--help"],
                       capture_output=True, text=True)
    return r.returncode == 0


def baked_models(real: Path, models: Path, frames: str) -> Path:
    """`datagen bake-textures REAL/data/NNNN --models MODELS --frames FRAMES` for each video
    (bake-textures bakes one video: the GT poses of two disagree by ~1 cm), the objects'
    folders gathered into one models folder (cached); an object two videos show keeps the
    first video's texture (the shared clips share no class); the objects no video shows are
    linked to their MODELS folders."""
    if not bake_available():
        raise BenchError("bake-textures is missing: this checkout has no `datagen "
                         "bake-textures` command (issue 37), so --bake-frames cannot bake")
    key = hashlib.sha256(f"{folder_digest(real / 'data')}{folder_digest(models)}{frames}"
                         .encode()).hexdigest()[:12]

    def bake(tmp: Path) -> None:
        tmp.mkdir(parents=True)
        for video in sorted(d for d in (real / "data").iterdir() if d.is_dir()):
            one = tmp.parent / f"{tmp.name}-{video.name}"
            shutil.rmtree(one, ignore_errors=True)
            _datagen(["bake-textures", str(video), "--models", str(models), "--out", str(one),
                      "--frames", frames], f"from frames {frames} of {video}")
            for obj in sorted(d for d in one.iterdir() if d.is_dir()):
                if (tmp / obj.name).exists():
                    print(f"  {obj.name}: baked in an earlier video too; that texture kept")
                else:
                    obj.rename(tmp / obj.name)
            shutil.rmtree(one)
        for obj in sorted(d for d in models.iterdir() if d.is_dir()):
            if not (tmp / obj.name).exists():  # not baked (no video shows it): as it was
                (tmp / obj.name).symlink_to(obj.resolve(), target_is_directory=True)

    return _cached(f"baked-{key}", bake)
