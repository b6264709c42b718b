"""Where each texel of a texture lies on its mesh.

Conventions (the OBJ / OpenGL ones every loader here uses; render/materials.py samples the
same way): texture coordinates (u, v) in [0, 1], v up, so a point (u, v) falls at image
column x = u·W and row y = (1 − v)·H, and the centre of texel (row r, column c) is at
x = c + 0.5, y = r + 0.5, i.e. u = (c + 0.5)/W, v = 1 − (r + 0.5)/H.

A texel belongs to the triangle whose UV image covers its centre. Texels within one texel of
a chart's border, outside every triangle, also get a surface point (the nearest point of the
nearest triangle): a renderer's bilinear lookup at a chart's edge reads them, so they must
carry the colour of the surface there, not a neighbouring chart's.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from datagen.errors import InputError

log = logging.getLogger(__name__)

#: texture sides accepted (2048 by default; 8192² texels hold ~3 GB of working arrays)
MIN_RESOLUTION, MAX_RESOLUTION = 16, 8192
#: share of a mesh's covered texels claimed by two triangles above which its UVs are taken
#: as overlapping (mirrored or stacked charts: one texel, two places) and replaced
MAX_OVERLAP = 0.02
#: candidate texels per vectorised batch (bounds the working memory to ~0.5 GB)
BATCH = 3_000_000


def check_resolution(res: object, where: str = "--resolution") -> int:
    if isinstance(res, bool) or not isinstance(res, int | np.integer):
        raise InputError(f"{where} must be a whole number of texels, got {res!r}")
    if not MIN_RESOLUTION <= int(res) <= MAX_RESOLUTION:
        raise InputError(f"{where} {res}: a texture side must be {MIN_RESOLUTION}.."
                         f"{MAX_RESOLUTION} texels")
    return int(res)


@dataclass
class UvMesh:
    """A mesh with one texture coordinate per vertex (vertices split along UV seams).
    `vmap[i]`: the input mesh's vertex that vertex i copies; `source`: "mesh" (its own UVs)
    or "xatlas" (an atlas made here)."""

    vertices: np.ndarray  # (V, 3) float64, the mesh's own units and frame
    faces: np.ndarray  # (F, 3) int64, the input's face order
    uv: np.ndarray  # (V, 2) float64
    vmap: np.ndarray  # (V,) int64
    source: str


def uv_mesh(vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray | None,
            resolution: int) -> UvMesh:
    """The mesh's own UVs where they are usable (one per vertex, finite, inside [0, 1], not
    overlapping); otherwise an atlas made by xatlas."""
    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    if uv is not None:
        uv = np.asarray(uv, np.float64)
        why = _unusable(uv, V, F, resolution)
        if why is None:
            return UvMesh(V, F, uv, np.arange(len(V)), "mesh")
        log.info("mesh UVs not used (%s): making an atlas with xatlas", why)
    return _atlas(V, F)


def _unusable(uv: np.ndarray, V: np.ndarray, F: np.ndarray, res: int) -> str | None:
    if uv.shape != (len(V), 2):
        return f"{len(uv)} UVs for {len(V)} vertices"
    if not np.isfinite(uv).all():
        return "not finite"
    if uv.min() < -1e-3 or uv.max() > 1 + 1e-3:
        return "outside [0, 1] (a repeating texture)"
    t = uv[F]
    area = np.abs(_cross2(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])) * 0.5
    if (area <= 0).mean() > 0.05:
        return "more than 5 % of the triangles have no UV area"
    lay = rasterise(uv, F, min(res, 512), margin=0.0)
    counts = np.bincount(lay.index[lay.inside], minlength=1)
    covered = (counts > 0).sum()
    if covered == 0 or (counts > 1).sum() > MAX_OVERLAP * covered:
        return "charts overlap"
    return None


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]


def _atlas(V: np.ndarray, F: np.ndarray) -> UvMesh:
    try:
        import xatlas
    except ImportError:  # a dependency: only a broken install lacks it
        raise InputError("the mesh has no usable UVs and the xatlas package is missing "
                         "(pip install xatlas)") from None
    vmap, idx, uvs = xatlas.parametrize(V.astype(np.float32), F.astype(np.uint32))
    vmap = np.asarray(vmap, np.int64)
    return UvMesh(V[vmap], np.asarray(idx, np.int64), np.asarray(uvs, np.float64), vmap,
                  "xatlas")


@dataclass
class Layout:
    """Texels that lie on the surface: flat index r·W + c, triangle, barycentric weights
    (of the triangle's corners, summing to 1), and whether the centre is inside it."""

    resolution: int
    index: np.ndarray  # (M,) int64
    face: np.ndarray  # (M,) int64, sorted
    bary: np.ndarray  # (M, 3) float32
    inside: np.ndarray  # (M,) bool



def rasterise(uv: np.ndarray, faces: np.ndarray, res: int, margin: float = 1.0) -> Layout:
    """Every texel whose centre lies inside a UV triangle, or within `margin` texels of one
    (those get the nearest triangle, barycentrics clamped onto it). Vectorised over
    triangles in batches of candidate texels (each triangle's bounding box)."""
    P = np.asarray(uv, np.float64)[np.asarray(faces)]  # (F, 3, 2)
    x = P[..., 0] * res - 0.5  # texel-centre coordinates: centre of column c at x = c
    y = (1.0 - P[..., 1]) * res - 0.5
    c0 = np.clip(np.floor(x.min(1) - margin), 0, res - 1).astype(np.int64)
    c1 = np.clip(np.ceil(x.max(1) + margin), 0, res - 1).astype(np.int64)
    r0 = np.clip(np.floor(y.min(1) - margin), 0, res - 1).astype(np.int64)
    r1 = np.clip(np.ceil(y.max(1) + margin), 0, res - 1).astype(np.int64)
    bw, bh = c1 - c0 + 1, r1 - r0 + 1
    d = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    good = np.abs(d) > 1e-12
    n = np.where(good, bw * bh, 0)
    parts: list[tuple[np.ndarray, ...]] = []
    starts = np.concatenate([[0], np.cumsum(n)])
    lo = 0
    while lo < len(n):  # batches of whole triangles, about BATCH candidates each
        hi = int(np.searchsorted(starts, starts[lo] + BATCH, side="right"))
        hi = max(hi - 1, lo + 1)
        parts.append(_candidates(np.arange(lo, min(hi, len(n))), n, x, y, d, c0, r0, bw,
                                 res, margin))
        lo = hi
    if not parts:
        raise InputError("the mesh has no triangle with UV area")
    idx, fac, bary, dist = (np.concatenate(a) for a in zip(*parts, strict=True))
    inside = dist <= 0
    owned = np.zeros(res * res, bool)
    owned[idx[inside]] = True
    # border texels: not covered by any triangle; the nearest triangle takes them
    out = ~inside & ~owned[idx]
    o = np.nonzero(out)[0]
    o = o[np.lexsort((dist[o], idx[o]))]
    first = np.ones(len(o), bool)
    first[1:] = idx[o][1:] != idx[o][:-1]
    keep = np.concatenate([np.nonzero(inside)[0], o[first]])
    keep = keep[np.argsort(fac[keep], kind="stable")]  # grouped by triangle (Layout.ranges)
    b = np.clip(bary[keep], 0.0, None)
    b /= b.sum(1, keepdims=True)
    return Layout(res, idx[keep], fac[keep], b.astype(np.float32), inside[keep])


def _candidates(tri: np.ndarray, n: np.ndarray, x: np.ndarray, y: np.ndarray, d: np.ndarray,
                c0: np.ndarray, r0: np.ndarray, bw: np.ndarray, res: int, margin: float
                ) -> tuple[np.ndarray, ...]:
    """The candidate texels of triangles `tri` with barycentrics and their distance (texels)
    outside the triangle (≤ 0 inside), those within `margin` kept."""
    cnt = n[tri]
    t = np.repeat(tri, cnt)
    off = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    cx = c0[t] + off % bw[t]
    cy = r0[t] + off // bw[t]
    px, py = cx.astype(np.float64), cy.astype(np.float64)
    X, Y = x[t], y[t]
    l0 = ((X[:, 1] - px) * (Y[:, 2] - py) - (Y[:, 1] - py) * (X[:, 2] - px)) / d[t]
    l1 = ((X[:, 2] - px) * (Y[:, 0] - py) - (Y[:, 2] - py) * (X[:, 0] - px)) / d[t]
    lam = np.stack([l0, l1, 1.0 - l0 - l1], 1)
    # height of each corner over the opposite edge: -λ_i·h_i is the distance beyond that edge
    edge = np.stack([np.hypot(X[:, 2] - X[:, 1], Y[:, 2] - Y[:, 1]),
                     np.hypot(X[:, 0] - X[:, 2], Y[:, 0] - Y[:, 2]),
                     np.hypot(X[:, 1] - X[:, 0], Y[:, 1] - Y[:, 0])], 1)
    h = np.abs(d[t])[:, None] / np.maximum(edge, 1e-12)
    dist = np.max(-lam * h, axis=1)
    ok = dist <= margin
    return (cy[ok] * res + cx[ok], t[ok], lam[ok], dist[ok])


def surface_points(mesh: UvMesh, lay: Layout) -> tuple[np.ndarray, np.ndarray]:
    """(points (M, 3), unit normals (M, 3)) of the texels, in the mesh's frame: points
    interpolated from the corners, normals of the geometric face (the file's vertex normals
    may be scaled or wrong)."""
    V, F = mesh.vertices, mesh.faces
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-20)
    corner = F[lay.face]
    b = lay.bary
    pts = V[corner[:, 0]] * b[:, :1] + V[corner[:, 1]] * b[:, 1:2] + V[corner[:, 2]] * b[:, 2:]
    return pts, fn[lay.face]


def sample_texture(tex: np.ndarray, uv: np.ndarray, nearest: bool = False) -> np.ndarray:
    import cv2

    """The texture at (n, 2) UVs, bilinear (or nearest) and wrapping, as a renderer reads
    it: texel centres at u = (c + 0.5)/W, v = 1 - (r + 0.5)/H."""
    n, row = len(uv), 4096  # remap's maps stay under 32767 rows and columns
    rows = -(-n // row)
    x = np.zeros(rows * row, np.float32)
    y = np.zeros(rows * row, np.float32)
    x[:n] = uv[:, 0] * tex.shape[1] - 0.5
    y[:n] = (1 - uv[:, 1]) * tex.shape[0] - 0.5
    out = cv2.remap(np.ascontiguousarray(tex), x.reshape(rows, row), y.reshape(rows, row),
                    cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_WRAP)
    return out.reshape((rows * row,) + tex.shape[2:])[:n]
