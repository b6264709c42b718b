"""Sampling helpers of the ray-cast shading: stratified light and hemisphere sample tables,
the pixel dither, and the same-surface smoothing and edge masks of an image of hits."""

from __future__ import annotations

import numpy as np

BAYER4 = np.array([[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]], np.float32)


def surface_edges(gid: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels whose surface differs from a 4-neighbour's (another geometry,
    nothing, or a depth step over 2 %)."""
    e = np.zeros(gid.shape, bool)
    tt = np.where(np.isfinite(t), t, 1e9)
    for a, b in (((slice(None), slice(1, None)), (slice(None), slice(None, -1))),
                 ((slice(1, None), slice(None)), (slice(None, -1), slice(None)))):
        diff = (gid[a] != gid[b]) | (np.abs(tt[a] - tt[b]) > 0.02 * np.minimum(tt[a], tt[b]))
        e[a] |= diff
        e[b] |= diff
    return e


def smooth_same_surface(img: np.ndarray, gid: np.ndarray, t: np.ndarray,
                        r: int = 3) -> np.ndarray:
    """Mean of `img` (H, W, C) over the (2r + 1)^2 neighbourhood restricted to the same
    surface (geometry id, depth within 2 %): shadow and occlusion samples of neighbouring
    pixels averaged, edges kept. Separable (rows, then columns); shifted views, no copies."""
    out = img
    tol = 0.02 * t
    for axis in (1, 0):
        acc = out.copy()
        cnt = np.ones(gid.shape, np.float32)
        n = gid.shape[axis]
        for k in range(1, r + 1):
            a = [slice(None), slice(None)]
            b = [slice(None), slice(None)]
            a[axis], b[axis] = slice(k, n), slice(0, n - k)  # a pixel and its neighbour k back
            ta, tb = tuple(a), tuple(b)
            same = (gid[ta] == gid[tb]) & (np.abs(t[ta] - t[tb]) <= tol[ta])
            w = same.astype(np.float32)
            acc[ta] += out[tb] * w[..., None]
            cnt[ta] += w
            same_b = (np.abs(t[ta] - t[tb]) <= tol[tb]) & (gid[ta] == gid[tb])
            wb = same_b.astype(np.float32)
            acc[tb] += out[ta] * wb[..., None]
            cnt[tb] += wb
        out = acc / cnt[..., None]
    return out


#: sample tables: 16 strata (the stratified number of a pixel) x 32 turns (its random one)
STRATA, TURNS = 16, 32


def disc_points() -> np.ndarray:
    """(STRATA * TURNS, 2) points of the unit disc: stratum k at radius sqrt((k + .5) / K)
    (equal areas), angle by the golden ratio of k plus the turn."""
    k = (np.arange(STRATA)[:, None] + 0.5) / STRATA
    j = np.arange(TURNS)[None, :] / TURNS
    r = np.sqrt(k) * np.ones_like(j)
    phi = 2 * np.pi * (j + k * 0.618034 * 7)
    return np.stack([r * np.cos(phi), r * np.sin(phi)], -1).reshape(-1, 2)


def sphere_points() -> np.ndarray:
    """(STRATA * TURNS, 3) points of the unit sphere: stratum k a band of equal area in z."""
    k = (np.arange(STRATA)[:, None] + 0.5) / STRATA
    j = np.arange(TURNS)[None, :] / TURNS
    z = (1 - 2 * k) * np.ones_like(j)
    phi = 2 * np.pi * (j + k * 0.618034 * 7)
    rr = np.sqrt(1 - z ** 2)
    return np.stack([rr * np.cos(phi), rr * np.sin(phi), z], -1).reshape(-1, 3).astype(np.float32)


DISC = disc_points()
SPHERE = sphere_points()


def disc_table(axis: np.ndarray) -> np.ndarray:
    """The disc sample table (STRATA * TURNS, 3) in the plane perpendicular to `axis`."""
    a = np.asarray(axis, np.float64) / max(float(np.linalg.norm(axis)), 1e-9)
    ref = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(a, ref)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    return (DISC[:, :1] * e1 + DISC[:, 1:] * e2).astype(np.float32)
