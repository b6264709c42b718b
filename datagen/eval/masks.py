"""Mask scores.

- Weighted F-measure F_β^w (Margolin, Zelnik-Manor and Tal, CVPR 2014), a port of their
  WFb.m: the error map E = |FG − GT|; outside the object each error takes the value at its
  nearest object pixel (so edges are handled right), then a 7×7 Gaussian with σ = 5 (zero
  padding) spreads it; inside the object the smaller of E and the spread error counts; errors
  outside are weighted by B = 2 − exp(ln(0.5)/5 · d) with d the distance to the object (5-px
  importance decay); R^w = 1 − mean(E^w over the object), P^w = TP^w / (TP^w + FP^w),
  F_β^w = (1 + β²) · P^w · R^w / (β² · P^w + R^w) with β = 1 (the thesis' eq. 4.2 has a typo).
- Instance mIoU: per image and class, the predicted instances are matched to the true ones
  by the Hungarian method on IoU; each true instance scores its match's IoU, 0 without one;
  the mean over all true instances.
"""

from __future__ import annotations

import numpy as np

EPS = np.spacing(1.0)  # MATLAB's eps


def gaussian_kernel(size: int = 7, sigma: float = 5.0) -> np.ndarray:
    """MATLAB's fspecial('gaussian', size, sigma)."""
    r = (size - 1) / 2
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    h = np.exp(-(x * x + y * y) / (2 * sigma * sigma))
    h[h < np.finfo(float).eps * h.max()] = 0
    return h / h.sum()


def weighted_fmeasure(fg: np.ndarray, gt: np.ndarray, beta: float = 1.0) -> float:
    """F_β^w of a foreground map `fg` (values in [0, 1]) against a binary `gt`. Callers
    score only images whose `gt` has the class; an empty `gt` gives 0 (as py_sod_metrics)."""
    from scipy import ndimage

    gt = np.asarray(gt, bool)
    fg = np.asarray(fg, float)
    if not gt.any():
        return 0.0
    E = np.abs(fg - gt)
    dist, (iy, ix) = ndimage.distance_transform_edt(~gt, return_indices=True)
    Et = E.copy()
    out = ~gt
    Et[out] = E[iy[out], ix[out]]
    EA = ndimage.correlate(Et, gaussian_kernel(), mode="constant", cval=0.0)
    min_e = E.copy()
    sel = gt & (EA < E)
    min_e[sel] = EA[sel]
    B = np.ones_like(E)
    B[out] = 2 - np.exp(np.log(0.5) / 5 * dist[out])
    Ew = min_e * B
    tp = float(gt.sum()) - float(Ew[gt].sum())
    fp = float(Ew[out].sum())
    R = 1 - float(Ew[gt].mean())
    P = tp / (EPS + tp + fp)
    return float((1 + beta ** 2) * R * P / (EPS + beta ** 2 * P + R))


def confusion(gt: np.ndarray, pred: np.ndarray, n: int) -> np.ndarray:
    """(n, n) pixel counts, rows the true class, columns the predicted one."""
    g = np.clip(gt.astype(np.int64).ravel(), 0, n - 1)
    p = np.clip(pred.astype(np.int64).ravel(), 0, n - 1)
    return np.bincount(g * n + p, minlength=n * n).reshape(n, n)


def instance_ious(gts: list[np.ndarray], preds: list[np.ndarray]) -> list[float]:
    """Each true instance's IoU with its Hungarian match among `preds` (0 unmatched)."""
    if not gts:
        return []
    if not preds:
        return [0.0] * len(gts)
    from scipy.optimize import linear_sum_assignment

    iou = np.zeros((len(gts), len(preds)))
    for i, g in enumerate(gts):
        for j, p in enumerate(preds):
            u = np.logical_or(g, p).sum()
            iou[i, j] = np.logical_and(g, p).sum() / u if u else 0.0
    rows, cols = linear_sum_assignment(-iou)
    out = [0.0] * len(gts)
    for r, c in zip(rows, cols, strict=True):
        out[r] = float(iou[r, c])
    return out
