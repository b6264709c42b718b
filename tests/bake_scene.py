"""A synthetic posed RGB-D scene for the bake-textures tests: a textured box (its own UV
atlas, 6 faces in a 3 x 2 grid) drawn from known poses by a small ray caster of its own (the
texture looked up bilinearly at the hit's UV, pixel centres at integer coordinates), written
as a BOP scene with the box's mesh, without its texture, in a separate models folder."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from datagen.bake.uvmap import sample_texture

W, H = 320, 240
K = np.array([[300.0, 0, 160.0], [0, 300.0, 120.0], [0, 0, 1]])
HALF = np.array([0.05, 0.04, 0.03])  # the box's half extents, metres
TEX = 512


def box_with_uv() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices (24, 3), faces (12, 3), uv (24, 2)): each face its own cell of a 3 x 2 grid
    (a 4 % margin inside the cell)."""
    V, F, UV = [], [], []
    for k, (axis, sign) in enumerate([(a, s) for a in range(3) for s in (1, -1)]):
        u_ax, v_ax = [a for a in range(3) if a != axis]
        corners = []
        for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            p = np.zeros(3)
            p[axis] = sign * HALF[axis]
            p[u_ax] = du * HALF[u_ax] * sign  # mirrored on the -side: outward winding
            p[v_ax] = dv * HALF[v_ax]
            corners.append(p)
        cx, cy = k % 3, k // 3
        m = 0.04
        for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
            UV.append([(cx + m + du * (1 - 2 * m)) / 3, (cy + m + dv * (1 - 2 * m)) / 2])
        b = 4 * k
        tri = [[b, b + 1, b + 2], [b, b + 2, b + 3]]
        n = np.cross(corners[1] - corners[0], corners[2] - corners[0])
        if np.dot(n, corners[0]) < 0:
            tri = [[t[0], t[2], t[1]] for t in tri]
        V += corners
        F += tri
    return np.array(V), np.array(F), np.array(UV)


def texture(seed: int = 0) -> np.ndarray:
    """(TEX, TEX, 3) uint8: smooth colour blobs with printed-like detail (values 30..225)."""
    rng = np.random.default_rng(seed)
    img = np.zeros((TEX, TEX, 3), np.float32)
    for size, amp in ((6, 60.0), (24, 35.0), (64, 20.0)):
        n = rng.normal(size=(size, size, 3)).astype(np.float32)
        img += cv2.resize(n, (TEX, TEX), interpolation=cv2.INTER_CUBIC) * amp
    img = 127 + img
    return np.clip(img, 30, 225).astype(np.uint8)


def look_at(eye: np.ndarray, target: np.ndarray = np.zeros(3)) -> np.ndarray:
    """T_cam_obj of a camera at `eye` (object frame) looking at `target`, OpenCV axes."""
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0, 0, 1.0])
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0, 0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])  # rows: camera axes in the object frame
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ eye
    return T


def ring(n: int, dist: float = 0.45, elev_deg: float = 35.0) -> list[np.ndarray]:
    e = np.radians(elev_deg)
    return [look_at(dist * np.array([np.cos(a) * np.cos(e), np.sin(a) * np.cos(e), np.sin(e)]))
            for a in np.linspace(0, 2 * np.pi, n, endpoint=False) + 0.3]




@dataclass
class Drawn:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth_mm: np.ndarray  # (H, W) uint16
    ids: np.ndarray  # (H, W) int: -1 none, else the body's index


@dataclass
class Body:
    V: np.ndarray
    F: np.ndarray
    uv: np.ndarray | None
    tex: np.ndarray | None
    colour: tuple = (0, 200, 0)
    T: list[np.ndarray] = field(default_factory=list)  # T_cam_obj per frame


def draw(bodies: list[Body], f: int) -> Drawn:
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for b in bodies:
        T = b.T[f]
        scene.add_triangles(o3d.core.Tensor((b.V @ T[:3, :3].T + T[:3, 3]).astype(np.float32)),
                            o3d.core.Tensor(b.F.astype(np.uint32)))
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((H, W))], -1)
    a = scene.cast_rays(o3d.core.Tensor(np.concatenate([np.zeros_like(d), d], -1)
                                        .astype(np.float32)))
    t = a["t_hit"].numpy()
    hit = np.isfinite(t)
    gid = np.where(hit, a["geometry_ids"].numpy().astype(np.int64), -1)
    rgb = np.full((H, W, 3), 40, np.uint8)
    for g, b in enumerate(bodies):
        m = gid == g
        if b.tex is None:
            rgb[m] = b.colour
            continue
        f3 = b.F[a["primitive_ids"].numpy()[m]]
        ab = a["primitive_uvs"].numpy()[m]
        wts = np.stack([1 - ab[:, 0] - ab[:, 1], ab[:, 0], ab[:, 1]], 1)
        rgb[m] = sample_texture(b.tex, np.einsum("nk,nkj->nj", wts, b.uv[f3]))
    depth = np.where(hit, np.round(t * 1000), 0).astype(np.uint16)
    return Drawn(rgb, depth, gid)


def write_obj(path: Path, V: np.ndarray, F: np.ndarray, uv: np.ndarray | None) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"v {a:.6f} {b:.6f} {c:.6f}" for a, b, c in V]
    if uv is not None:
        lines += [f"vt {a:.6f} {b:.6f}" for a, b in uv]
        lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in F + 1]
    else:
        lines += [f"f {a} {b} {c}" for a, b, c in F + 1]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_scene(root: Path, bodies: list[Body], frames: list[Drawn],
                gt_bodies: list[int] | None = None, masks: bool = True) -> Path:
    """A BOP scene root/train/000000 of the drawn frames (image ids 1..n); `gt_bodies`: the
    bodies written into scene_gt.json (default all; obj_id = index + 1)."""
    sd = root / "train" / "000000"
    for sub in ("rgb", "depth", "mask_visib"):
        (sd / sub).mkdir(parents=True, exist_ok=True)
    cams, gts = {}, {}
    which = list(range(len(bodies))) if gt_bodies is None else gt_bodies
    for i, fr in enumerate(frames):
        im = i + 1
        cv2.imwrite(str(sd / "rgb" / f"{im:06d}.png"), fr.rgb[..., ::-1])
        cv2.imwrite(str(sd / "depth" / f"{im:06d}.png"), fr.depth_mm)
        cams[str(im)] = {"cam_K": K.ravel().tolist(), "depth_scale": 1.0}
        gts[str(im)] = []
        for g, b in enumerate(bodies):
            if g not in which:
                continue
            T = b.T[i]
            if masks:
                cv2.imwrite(str(sd / "mask_visib" / f"{im:06d}_{len(gts[str(im)]):06d}.png"),
                            np.where(fr.ids == g, 255, 0).astype(np.uint8))
            gts[str(im)].append({"obj_id": g + 1, "cam_R_m2c": T[:3, :3].ravel().tolist(),
                                 "cam_t_m2c": (T[:3, 3] * 1000).tolist()})
    (sd / "scene_camera.json").write_text(json.dumps(cams))
    (sd / "scene_gt.json").write_text(json.dumps(gts))
    return sd
