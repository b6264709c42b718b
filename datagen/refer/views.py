"""Where a view of a datagen output came from, for `refer`: the world's up direction in the
camera frame (a render's +z, label-icp's support plane) and the view's depth in metres, read
from the output or from the dataset it was made from (a BOP tree's depth with its
scene_camera.json, a YCB-Video frame's depth with its meta.mat); and the xyz map a view's
depth gives, as floats or as the 16-bit PNG of `--xyz-png`."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from datagen.errors import InputError
from datagen.io.bop import load_scene_camera
from datagen.io.outputs import read_manifest, read_roots
from datagen.io.readers import numbers
from datagen.io.values import factor_depth, read_mat


def world_up(base: Path) -> np.ndarray | None:
    """Up in the world frame of a datagen output's BOP cameras: +z for render and demo
    (pybullet's world), the support plane's normal for label-icp; None when not known."""
    man = base / "dataset.json"
    data = read_manifest(base)
    if data is None:
        return None
    plane = data.get("support_plane")
    if plane is not None:
        try:
            n = numbers(plane, (4,), "support_plane", man)[:3]
        except InputError:
            raise InputError("support_plane must be 4 finite numbers [a, b, c, d]", man) \
                from None
        if not np.linalg.norm(n) > 1e-9:  # "up" would be NaN: every relation lost
            raise InputError("support_plane has a zero normal [a, b, c]: no up direction",
                             man)
        return n / np.linalg.norm(n)
    cmd = str(data.get("command", ""))
    if cmd.startswith(("datagen render", "datagen demo")):
        return np.array([0.0, 0.0, 1.0])
    return None


def camera_up(root: Path, image: dict, source: Path | None = None) -> np.ndarray:
    """Up in the camera frame: the world's up (world_up) turned by the BOP scene camera's
    cam_R_w2c, from the output or its source dataset; else the camera's -y."""
    parts = Path(image["file_name"]).parts
    for base in (root, source) if source is not None else (root,):
        if len(parts) < 4 or parts[-2] not in ("rgb", "gray"):
            break
        cam = base / Path(*parts[:-2]) / "scene_camera.json"
        up_w = world_up(base)
        if cam.is_file() and up_w is not None:
            rec = scene_camera(cam).get(int(image.get("im_id", -1)))
            if rec is not None and rec.T_cam_world is not None:
                up = rec.T_cam_world[:3, :3] @ up_w
                return up / np.linalg.norm(up)
    return np.array([0.0, -1.0, 0.0])


@functools.lru_cache(maxsize=8)
def scene_camera(path: Path) -> dict:
    """A scene's scene_camera.json, read once for all its views."""
    return load_scene_camera(path)


def source_dataset(root: Path) -> Path | None:
    """A parts-from-poses output's source dataset (its depth lives there)."""
    roots = read_roots(root, read_manifest(root))
    return roots[1] if len(roots) > 1 else None


def depth_of(root: Path, image: dict, source: Path | None = None) -> np.ndarray | None:
    """The view's depth in metres (0 = none), or None when the output (or the dataset it
    was made from, `source`) has none."""
    from datagen.io.readers import read_png

    h, w = int(image["height"]), int(image["width"])
    rel = Path(image["file_name"])
    for base in (root, source) if source is not None else (root,):
        if len(rel.parts) < 4 or rel.parts[-2] != "rgb":
            break
        p = base / Path(*rel.parts[:-2]) / "depth" / f"{rel.stem}.png"
        cam = base / Path(*rel.parts[:-2]) / "scene_camera.json"
        if p.is_file() and cam.is_file():
            rec = scene_camera(cam).get(image.get("im_id", -1))
            scale = (rec.depth_scale if rec is not None else 1.0) / 1000.0
            return read_png(p, "depth", (h, w), np.uint16).astype(np.float32) * scale
    colour = (root / rel).resolve()
    if colour.name.endswith("-color.png") or colour.name.endswith("-color.jpg"):
        stem = str(colour)[: -len("-color.png")]
        p, meta = Path(stem + "-depth.png"), Path(stem + "-meta.mat")
        if p.is_file() and meta.is_file():
            factor = factor_depth(read_mat(meta).get("factor_depth"), meta)
            return read_png(p, "depth", (h, w), np.uint16).astype(np.float32) / factor
    return None


#: --xyz-png: per channel (x, y, z) the metres mapped linearly onto 1..65535; 0 = no depth
XYZ_PNG_RANGE = ((-2.0, 2.0), (-2.0, 2.0), (0.0, 4.0))


def xyz_png(xyz: np.ndarray) -> np.ndarray:
    """The xyz map as uint16 (H, W, 3) in x, y, z order: v -> 1 + round((v - lo) / (hi - lo)
    * 65534), clipped to the range; 0 in all three channels where the depth is 0 (about
    0.06 mm a step in x and y, 0.06 mm in z)."""
    out = np.zeros(xyz.shape, np.uint16)
    valid = xyz[..., 2] > 0
    for c, (lo, hi) in enumerate(XYZ_PNG_RANGE):
        v = np.clip((xyz[..., c] - lo) / (hi - lo), 0.0, 1.0)
        out[..., c] = np.where(valid, 1 + np.round(v * 65534), 0).astype(np.uint16)
    return out


def xyz_map(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """H x W x 3 float32 points in the OpenCV camera frame (metres), 0 where depth is 0."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    z = depth.astype(np.float64)
    out = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], -1)
    return out.astype(np.float32)
