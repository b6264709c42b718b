"""Colours for the texels no frame saw: on a grid of every 4th texel from the nearest seen
surface (in 3D, so the unseen bottom of a box takes the colour of its sides' lower edges, not
of whatever chart lies next to it in the atlas), then push-pull from those and the seen ones
over the rest, including the texels outside every chart, so a renderer's filtering at a
chart's border and its mip-maps read plausible colours, never black."""

from __future__ import annotations

import numpy as np

#: observed texels the nearest-neighbour fill draws from (a random-free, even subsample)
MAX_SOURCES = 100_000


def fill_surface(colour: np.ndarray, observed: np.ndarray, points: np.ndarray,
                 pick: np.ndarray | None = None, k: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """(colours (M, 3), filled (M,) bool): the unobserved texels where `pick` holds (all
    where None) set to the inverse-distance mean of the k nearest observed texels (by
    surface point). Nothing observed: a neutral grey everywhere."""
    from scipy.spatial import cKDTree

    out = colour.copy()
    miss = ~observed & (True if pick is None else pick)
    if not miss.any():
        return out, miss
    src = np.nonzero(observed)[0]
    if len(src) == 0:
        out[:] = 128.0
        return out, np.ones(len(out), bool)
    if len(src) > MAX_SOURCES:
        src = src[:: -(-len(src) // MAX_SOURCES)]
    tree = cKDTree(points[src])
    kk = min(k, len(src))
    d, j = tree.query(points[miss], k=kk, workers=1)
    if kk == 1:
        d, j = d[:, None], j[:, None]
    wt = 1.0 / np.maximum(d, 1e-5)
    out[miss] = (colour[src[j]] * wt[..., None]).sum(1) / wt.sum(1, keepdims=True)
    return out, miss


def push_pull(img: np.ndarray, known: np.ndarray) -> np.ndarray:
    """`img` (H, W, C) float with the pixels where `known` is False filled from a pyramid of
    weighted averages of the known ones (push: halve with weights; pull: fill each level's
    holes from the coarser level)."""
    import cv2

    levels_img: list[np.ndarray] = [img.astype(np.float32) * known[..., None]]
    levels_w: list[np.ndarray] = [known.astype(np.float32)]
    while min(levels_w[-1].shape) > 1:
        wi, im = levels_w[-1], levels_img[-1]
        h, w = (wi.shape[0] + 1) // 2, (wi.shape[1] + 1) // 2
        levels_img.append(cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA))
        levels_w.append(cv2.resize(wi, (w, h), interpolation=cv2.INTER_AREA))
    cur = levels_img[-1] / np.maximum(levels_w[-1], 1e-12)[..., None]
    for im, wi in zip(reversed(levels_img[:-1]), reversed(levels_w[:-1]), strict=True):
        up = cv2.resize(cur, (wi.shape[1], wi.shape[0]), interpolation=cv2.INTER_LINEAR)
        if up.ndim == 2:
            up = up[..., None]
        a = np.clip(wi, 0, 1)[..., None]
        cur = im / np.maximum(wi, 1e-12)[..., None] * a + up * (1 - a)
        cur = np.where(wi[..., None] > 0, cur, up)
    out = img.astype(np.float32).copy()
    out[~known] = cur[~known]
    return out
