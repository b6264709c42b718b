"""What one posed frame sees of each object's texels.

A frame is ray cast once with every object of the frame at its pose (rays through the pixel
centres, OpenCV's convention: pixel (u, v) centred at integer image coordinates, as YCB-Video's
labels are). A texel contributes a colour sample only where

- it faces the camera (viewing angle under `max_angle_deg`) and projects inside the image;
- the ray-cast surface at its pixel is this object at the texel's depth (not another object
  in front, not the object's own far side);
- the measured depth there agrees with it (or is missing), so an occluder that has no model,
  a hand, is not painted on;
- it lies inside this object's silhouette and the dataset's visible mask, eroded by
  `erode_px`, and away from depth edges of the render and of the measurement: a small pose
  error moves edges first.

Its weight grows with how squarely and how closely the camera sees it (image pixels per unit
of surface: cos θ / z²) and with its distance from the nearest mask edge.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from datagen.o3d import load as load_open3d


@dataclass(frozen=True)
class ObserveConfig:
    max_angle_deg: float = 72.0  # between the view ray and the surface normal
    erode_px: int = 3  # masks eroded by this many pixels
    edge_px: int = 2  # depth edges widened by this many pixels
    depth_delta_m: float = 0.012  # measured vs posed depth
    render_tol_m: float = 0.002  # texel vs ray-cast depth (plus the slant of one pixel)


@dataclass
class Cast:
    """A frame's ray cast: per pixel z-depth (0 = no hit), the instance hit (-1 none), its
    triangle and the hit's barycentric coordinates (open3d's primitive_uvs)."""

    z: np.ndarray  # (H, W) float32
    inst: np.ndarray  # (H, W) int32
    prim: np.ndarray  # (H, W) int64
    uv: np.ndarray  # (H, W, 2) float32


def cast_image(meshes: Sequence[tuple[np.ndarray, np.ndarray] | None],
               poses: Sequence[np.ndarray], K: np.ndarray, width: int, height: int) -> Cast:
    """Ray cast (vertices (V, 3) metres, faces) of each instance at T_cam_obj; None: an
    instance without a mesh (not drawn)."""
    o3d = load_open3d()
    scene = o3d.t.geometry.RaycastingScene()
    ids: dict[int, int] = {}
    for k, (mf, T) in enumerate(zip(meshes, poses, strict=True)):
        if mf is None:
            continue
        V = mf[0] @ T[:3, :3].T + T[:3, 3]
        gid = scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)),
                                  o3d.core.Tensor(np.asarray(mf[1], np.uint32)))
        ids[int(gid)] = k
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    rays = np.concatenate([np.zeros_like(d), d], -1).astype(np.float32)
    ans = scene.cast_rays(o3d.core.Tensor(rays))
    t = ans["t_hit"].numpy()
    hit = np.isfinite(t)
    gids = ans["geometry_ids"].numpy().astype(np.int64)
    lut = np.full(max(ids, default=0) + 2, -1, np.int32)
    for g, k in ids.items():
        lut[g] = k
    inst = np.where(hit, lut[np.clip(gids, 0, len(lut) - 1)], -1).astype(np.int32)
    return Cast(np.where(hit, t, 0).astype(np.float32), inst,
                ans["primitive_ids"].numpy().astype(np.int64),
                ans["primitive_uvs"].numpy().astype(np.float32))


def depth_edges(z: np.ndarray, widen: int) -> np.ndarray:
    """Pixels next to a depth jump (> 1 cm and > 2 % of the depth) or a hole, widened."""
    import cv2

    zz = z.astype(np.float32)
    k = np.ones((3, 3), np.uint8)
    hi = cv2.dilate(zz, k)
    lo = cv2.erode(np.where(zz > 0, zz, np.float32(1e6)), k)
    edge = (hi - lo > np.maximum(0.01, 0.02 * zz)) & (zz > 0)
    if widen > 0:
        edge = cv2.dilate(edge.astype(np.uint8), np.ones((2 * widen + 1,) * 2, np.uint8)) > 0
    return edge


@dataclass
class Samples:
    """One frame's colour samples of one object's texels (indices into its texel list)."""

    texel: np.ndarray  # (n,) int64
    rgb: np.ndarray  # (n, 3) float32, the image's values 0..255
    weight: np.ndarray  # (n,) float32


@dataclass
class Surface:
    """An object's texels on its surface (object frame, metres): points and unit normals,
    grouped by triangle (`texels_of(faces)` gives the positions of those triangles'
    texels), and the triangles' centres and normals, to cull whole triangles first."""

    points: np.ndarray  # (M, 3) float32
    normals: np.ndarray  # (M, 3) float32
    face_centres: np.ndarray  # (F, 3)
    face_normals: np.ndarray  # (F, 3)
    starts: np.ndarray  # (F + 1,) texels of triangle f: starts[f]:starts[f + 1]

    def texels_of(self, faces: np.ndarray) -> np.ndarray:
        a, b = self.starts[faces], self.starts[faces + 1]
        cnt = b - a
        return np.repeat(a - np.cumsum(cnt) + cnt, cnt) + np.arange(cnt.sum())


def _apply(T: np.ndarray, p: np.ndarray, rotate_only: bool = False) -> np.ndarray:
    """T·p for (n, 3) points, written out per axis (a tall-thin matmul through BLAS costs
    more than this on a shared machine)."""
    out = np.empty((len(p), 3), np.float64)
    for i in range(3):
        out[:, i] = p[:, 0] * T[i, 0] + p[:, 1] * T[i, 1] + p[:, 2] * T[i, 2]
        if not rotate_only:
            out[:, i] += T[i, 3]
    return out


def observe(surf: Surface, T_cam_obj: np.ndarray, k: int, cast: Cast, allowed: np.ndarray,
            rgb: np.ndarray, depth_m: np.ndarray | None, K: np.ndarray,
            cfg: ObserveConfig) -> Samples:
    """The samples of instance `k`'s texels where `allowed` (its eroded, edge-free visible
    region) holds."""
    import cv2

    h, w = allowed.shape
    cmin = np.cos(np.radians(cfg.max_angle_deg))
    # whole triangles first: facing the camera (with a margin) and in front of it
    fc = _apply(T_cam_obj, surf.face_centres)
    fn = _apply(T_cam_obj, surf.face_normals, rotate_only=True)
    fcos = -(fc * fn).sum(1) / np.maximum(np.linalg.norm(fc, axis=1), 1e-9)
    faces = np.nonzero((fcos > cmin - 0.1) & (fc[:, 2] > 1e-3))[0]
    idx = surf.texels_of(faces)
    P = _apply(T_cam_obj, surf.points[idx])
    N = _apply(T_cam_obj, surf.normals[idx], rotate_only=True)
    zi = P[:, 2]
    cos = -(N * P).sum(1) / np.maximum(np.sqrt((P * P).sum(1)), 1e-9)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * P[:, 0] / zi + K[0, 2]
        v = K[1, 1] * P[:, 1] / zi + K[1, 2]
    ok = (cos > cmin) & (zi > 1e-3) & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
    idx, u, v, zi, cos = idx[ok], u[ok], v[ok], zi[ok], cos[ok]
    ui, vi = np.rint(u).astype(np.int64), np.rint(v).astype(np.int64)
    keep = allowed[vi, ui] & (cast.inst[vi, ui] == k)
    idx, u, v, zi, ui, vi, cos = (a[keep] for a in (idx, u, v, zi, ui, vi, cos))
    # the ray-cast depth at the texel's own position (bilinear: the region holds no edge)
    zr = _bilinear(cast.z, u, v)
    slant = zi / K[0, 0] * np.tan(np.arccos(np.clip(cos, 0.05, 1.0)))
    keep = np.abs(zi - zr) <= cfg.render_tol_m + 1.5 * slant
    if depth_m is not None:
        dm = depth_m[vi, ui]
        keep &= (dm <= 0) | (np.abs(dm - zi) <= cfg.depth_delta_m)
    idx, u, v, zi, cos = (a[keep] for a in (idx, u, v, zi, cos))
    col = _bilinear(rgb.astype(np.float32), u, v)
    # image pixels per unit of surface (cos θ / z²), less near the edges of the region
    edge_dist = cv2.distanceTransform(allowed.astype(np.uint8), cv2.DIST_L2, 3)
    wt = cos / np.square(zi) * np.clip(_bilinear(edge_dist, u, v) / 6.0, 0.25, 1.0)
    return Samples(idx.astype(np.int64), col.reshape(-1, 3).astype(np.float32),
                   wt.astype(np.float32))


def _bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """img at (u, v) (pixel centres at integer coordinates), bilinear; (n,) or (n, C)."""
    import cv2

    n = len(u)
    if n == 0:
        return np.zeros((0,) + img.shape[2:], np.float32)
    row = 4096  # remap takes maps under 32767 rows
    rows = -(-n // row)
    mx = np.zeros(rows * row, np.float32)
    my = np.zeros(rows * row, np.float32)
    mx[:n], my[:n] = u, v
    out = cv2.remap(np.ascontiguousarray(img, np.float32), mx.reshape(rows, row),
                    my.reshape(rows, row), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape((rows * row,) + img.shape[2:])[:n]


def allowed_region(cast: Cast, k: int, visible: np.ndarray | None,
                   depth_m: np.ndarray | None, cfg: ObserveConfig,
                   edges: np.ndarray) -> np.ndarray:
    """Where instance k's texels may be sampled: its ray-cast silhouette ∧ the dataset's
    visible mask, eroded, without the depth edges (`edges`: of the render and the depth)."""
    import cv2

    m = cast.inst == k
    if visible is not None:
        m &= visible
    if cfg.erode_px > 0:
        m = cv2.erode(m.astype(np.uint8), np.ones((2 * cfg.erode_px + 1,) * 2, np.uint8)) > 0
    return m & ~edges
