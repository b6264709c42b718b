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


def symmetries(sym_type: str, transforms: Sequence[Sequence[float]], axis: Sequence[float] | None,
               offset_mm: Sequence[float], steps: int = 36) -> list[np.ndarray]:
    """The object's symmetry transforms in metres, identity first: the discrete ones as
    given, a continuous axis sampled every 360/steps degrees (BOP samples at most 1 % of
    the diameter apart; callers pass steps for that)."""
    from scipy.spatial.transform import Rotation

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
