"""Pose error metrics as the papers compute them.

- ADD (Hinterstoisser et al. 2012): mean distance between the model points under the true
  and the estimated pose.
- ADD-S: for each point under the true pose, the distance to the closest point under the
  estimated pose, averaged (bop_toolkit's `adi`, the YCB-Video toolbox's `adi`).
- AUC: the YCB-Video toolbox's VOCap (PoseCNN, DenseFusion): errors in metres, those above
  0.1 m set to infinity, sorted; accuracy k/n at the k-th error; the area under the running
  maximum of that curve from 0 to 0.1 m, times 10. A missed instance counts as infinite.
- MSSD / MSPD (BOP 2019): the maximum 3D / 2D (projected) distance, minimised over the
  object's symmetries; recall averaged over the BOP thresholds.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from datagen.o3d import load as load_open3d

AUC_MAX_M = 0.1
LT_M = 0.02


def transform(pts: np.ndarray, T: np.ndarray) -> np.ndarray:
    return pts @ T[:3, :3].T + T[:3, 3]


def add(pts: np.ndarray, T_gt: np.ndarray, T_est: np.ndarray) -> float:
    """ADD in the points' unit."""
    return float(np.linalg.norm(transform(pts, T_gt) - transform(pts, T_est), axis=1).mean())


def adds(pts: np.ndarray, T_gt: np.ndarray, T_est: np.ndarray) -> float:
    """ADD-S in the points' unit."""
    from scipy.spatial import cKDTree

    d, _ = cKDTree(transform(pts, T_est)).query(transform(pts, T_gt), k=1)
    return float(np.mean(d))


def vocap(errors_m: npt.ArrayLike) -> float:
    """The YCB-Video toolbox's AUC of the accuracy-threshold curve up to 0.1 m, in [0, 1]
    (tables print it times 100). A literal port of its `VOCap(rec, prec)` as called there:
    D(D > 0.1) = inf; d = sort(D); accuracy = (1:n)/n."""
    D = np.asarray(errors_m, float).copy()
    if D.size == 0:
        return 0.0
    D[D > AUC_MAX_M] = np.inf
    d = np.sort(D)
    n = d.size
    accuracy = np.arange(1, n + 1) / n
    finite = np.isfinite(d)
    rec, prec = d[finite], accuracy[finite]
    if rec.size == 0:  # MATLAB's prec(end) fails there; the toolbox's catch gives 0
        return 0.0
    mrec = np.concatenate([[0.0], rec, [AUC_MAX_M]])
    mpre = np.concatenate([[0.0], prec, [prec[-1]]])
    for i in range(1, mpre.size):
        mpre[i] = max(mpre[i], mpre[i - 1])
    idx = np.flatnonzero(mrec[1:] != mrec[:-1]) + 1
    return float(np.sum((mrec[idx] - mrec[idx - 1]) * mpre[idx]) * 10)


def below(errors_m: npt.ArrayLike, threshold: float = LT_M) -> float:
    """Share of errors below `threshold` (infinite ones count, as misses)."""
    D = np.asarray(errors_m, float)
    return float((D < threshold).mean()) if D.size else 0.0


#: bop_toolkit's max_sym_disc_step: a continuous symmetry is sampled so that the point
#: farthest from the axis moves at most this share of the diameter between samples
MAX_SYM_DISC_STEP = 0.01


def symmetries(sym_type: str, transforms: Sequence[Sequence[float]], axis: Sequence[float] | None,
               offset_mm: Sequence[float], steps: int | None = None) -> list[np.ndarray]:
    """The object's symmetry transforms in metres, identity first: the discrete ones as
    given, a continuous axis sampled at `steps` rotations 2 pi / steps apart, by default
    as bop_toolkit's misc.get_symmetry_transformations does (ceil(pi / MAX_SYM_DISC_STEP) =
    315 rotations, 1.14 degrees apart), so MSSD and MSPD match its values."""
    from scipy.spatial.transform import Rotation

    if steps is None:
        steps = int(np.ceil(np.pi / MAX_SYM_DISC_STEP))

    out = [np.eye(4)]
    for t in transforms if sym_type == "discrete" else ():
        T = np.reshape(np.asarray(t, float), (4, 4)).copy()
        T[:3, 3] /= 1000
        out.append(T)
    if sym_type == "continuous" and axis is not None:
        a = np.asarray(axis, float) / np.linalg.norm(axis)
        c = np.asarray(offset_mm, float) / 1000
        for k in range(1, steps):
            R = Rotation.from_rotvec(a * 2 * np.pi * k / steps).as_matrix()
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = c - R @ c
            out.append(T)
    return out


def mssd(pts: np.ndarray, T_gt: np.ndarray, T_est: np.ndarray,
         syms: Sequence[np.ndarray]) -> float:
    """Maximum symmetry-aware surface distance (points' unit)."""
    pe = transform(pts, T_est)
    return float(min(np.linalg.norm(pe - transform(pts, T_gt @ S), axis=1).max()
                     for S in syms))


def mspd(pts: np.ndarray, T_gt: np.ndarray, T_est: np.ndarray, syms: Sequence[np.ndarray],
         K: np.ndarray) -> float:
    """Maximum symmetry-aware projection distance (pixels)."""
    def proj(p: np.ndarray) -> np.ndarray:
        z = np.maximum(p[:, 2:3], 1e-9)
        return (p[:, :2] / z) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]

    pe = proj(transform(pts, T_est))
    return float(min(np.linalg.norm(pe - proj(transform(pts, T_gt @ S)), axis=1).max()
                     for S in syms))


#: BOP 2019 correctness thresholds: MSSD at these shares of the object diameter, MSPD at
#: these pixels times image width / 640
BOP_MSSD_TAU = np.arange(0.05, 0.51, 0.05)
BOP_MSPD_TAU = np.arange(5, 51, 5)


def bop_recall(errors: npt.ArrayLike, taus: np.ndarray) -> float:
    """Average over thresholds of the share of errors below each (misses are infinite)."""
    e = np.asarray(errors, float)
    if e.size == 0:
        return 0.0
    return float(np.mean([(e < t).mean() for t in taus]))


#: BOP 2019's VSD: misalignment tolerance tau (share of the diameter), the visibility
#: tolerance delta (metres) and the correctness thresholds theta
BOP_VSD_TAU = np.arange(0.05, 0.51, 0.05)
BOP_VSD_DELTA = 0.015
BOP_VSD_THETA = np.arange(0.05, 0.51, 0.05)


class DepthRenderer:
    """Z-depth of one mesh at a pose by ray casting (open3d), pixels in a window only."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        o3d = load_open3d()

        self.vertices = np.asarray(vertices, float)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(self.vertices.astype(np.float32)),
                                 o3d.core.Tensor(np.asarray(faces, np.uint32)))

    def window(self, T: np.ndarray, K: np.ndarray, w: int, h: int) -> tuple[int, int, int, int]:
        p = transform(self.vertices, T)
        p = p[p[:, 2] > 1e-6]
        if not len(p):
            return 0, 0, 0, 0
        u = K[0, 0] * p[:, 0] / p[:, 2] + K[0, 2]
        v = K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2]
        x0, x1 = np.clip([np.floor(u.min()) - 1, np.ceil(u.max()) + 2], 0, w)
        y0, y1 = np.clip([np.floor(v.min()) - 1, np.ceil(v.max()) + 2], 0, h)
        return int(x0), int(y0), int(x1), int(y1)

    def depth(self, T: np.ndarray, K: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
        """Z-depth (metres, 0 = no surface) in the window `box` = (x0, y0, x1, y1)."""
        o3d = load_open3d()

        x0, y0, x1, y1 = box
        if x1 <= x0 or y1 <= y0:
            return np.zeros((max(y1 - y0, 0), max(x1 - x0, 0)))
        vs, us = np.mgrid[y0:y1, x0:x1]
        d = np.stack([(us.ravel() - K[0, 2]) / K[0, 0], (vs.ravel() - K[1, 2]) / K[1, 1],
                      np.ones(us.size)], 1)
        R, t = T[:3, :3], T[:3, 3]
        rays = np.concatenate([np.broadcast_to(-R.T @ t, d.shape), d @ R], 1)
        hit = self.scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
        z = np.where(np.isfinite(hit), hit, 0.0)  # along rays with z = 1 in the camera
        return z.reshape(y1 - y0, x1 - x0)


def vsd(d_est: np.ndarray, d_gt: np.ndarray, d_test: np.ndarray, diameter: float,
        taus: np.ndarray = BOP_VSD_TAU, delta: float = BOP_VSD_DELTA) -> np.ndarray:
    """BOP's Visible Surface Discrepancy for each tau (times the diameter), as bop_toolkit's
    `vsd` in its bop19 visibility mode: all depths in metres, one window, 0 = none."""
    def visible(d_model: np.ndarray) -> np.ndarray:
        return ((d_model - d_test <= delta) | (d_test == 0)) & (d_model > 0)

    v_gt = visible(d_gt)
    v_est = visible(d_est) | (v_gt & (d_est > 0))
    inter, union = v_gt & v_est, v_gt | v_est
    n_union = int(union.sum())
    if n_union == 0:
        return np.ones(len(taus))
    dist = np.abs(d_est - d_gt)[inter]
    comp = int(n_union - inter.sum())
    return np.array([((dist >= tau * diameter).sum() + comp) / n_union for tau in taus])


def vsd_recall(errors: list[np.ndarray], thetas: np.ndarray = BOP_VSD_THETA) -> float:
    """Average over taus and thetas of the share of instances with VSD < theta (a miss is an
    error of 1 at every tau)."""
    if not errors:
        return 0.0
    E = np.stack(errors)  # (instances, taus)
    return float(np.mean([(E < th).mean() for th in thetas]))
