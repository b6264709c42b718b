"""One colour per texel from the samples of many frames, robustly.

1. A first consensus: per texel the weighted lower median of its samples by luminance (the
   colour of a real observation, not a blend; of two equal views the darker, since the usual
   outlier of a printed surface is a highlight).
2. Per frame and channel, one gain (least squares of the consensus on the frame's samples,
   over the samples near the consensus): the frames' exposure and white balance made to
   agree. The gains' weighted geometric mean is 1, so the video's overall colour stays.
3. A frame that disagrees with the consensus far more than the others (a misregistered pose,
   motion blur) is dropped.
4. The median again on the corrected samples, then the weighted mean of the samples within a
   robust band around it: noise averages out, highlights and misregistered views stay out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from datagen.bake.observe import Samples

#: a frame whose median disagreement is this many times the frames' median is dropped
DROP_FACTOR = 2.5
#: ... and at least this much (8-bit levels, RGB distance)
DROP_MIN = 12.0


@dataclass
class Combined:
    colour: np.ndarray  # (M, 3) float32, 0..255; NaN where unobserved
    observed: np.ndarray  # (M,) bool
    gains: np.ndarray  # (frames, 3)
    dropped: list[int]  # frame positions dropped as disagreeing
    frames_used: int  # frames that gave an inlier sample
    disagreement: float  # median RGB distance of the used samples from their texel's colour


def combine(samples: Sequence[Samples], n_texels: int) -> Combined:
    nf = len(samples)
    if nf == 0 or sum(len(s.texel) for s in samples) == 0:
        return Combined(np.full((n_texels, 3), np.nan, np.float32), np.zeros(n_texels, bool),
                        np.ones((nf, 3)), [], 0, float("nan"))
    tid = np.concatenate([s.texel for s in samples])
    rgb = np.concatenate([s.rgb for s in samples]).astype(np.float32)
    w = np.concatenate([s.weight for s in samples]).astype(np.float64)
    fid = np.concatenate([np.full(len(s.texel), f, np.int64) for f, s in enumerate(samples)])
    order = np.argsort(tid, kind="stable")  # texel groups, once
    tid, rgb, w, fid = tid[order], rgb[order], w[order], fid[order]
    m = _median(tid, rgb, w, n_texels)
    gains = np.ones((nf, 3))
    for _ in range(2):
        gains = _gains(rgb, m[tid], w, fid, nf, gains)
        m = _median(tid, rgb * gains[fid].astype(np.float32), w, n_texels)
    cor = np.clip(rgb * gains[fid].astype(np.float32), 0, 255)
    r = _dist(cor, m[tid])
    per_frame = _per_frame_median(r, fid, nf)
    have = np.bincount(fid, minlength=nf) > 0
    typical = float(np.median(per_frame[have]))
    dropped = [f for f in range(nf) if have[f] and have.sum() > 2
               and per_frame[f] > max(DROP_FACTOR * typical, DROP_MIN)]
    if dropped:
        keep = ~np.isin(fid, dropped)
        tid, cor, w, fid = tid[keep], cor[keep], w[keep], fid[keep]
        m = _median(tid, cor, w, n_texels)
        r = _dist(cor, m[tid])
    # inliers: within 2.5 robust sigmas of the median (at least 10 levels: sensor noise)
    sigma = 1.4826 * float(np.median(r)) if len(r) else 0.0
    inl = r <= max(2.5 * sigma, 10.0)
    wi = w * inl
    tot = np.bincount(tid, wi, n_texels)
    col = np.stack([np.bincount(tid, wi * cor[:, c], n_texels) for c in range(3)], 1)
    obs = tot > 0
    out = np.full((n_texels, 3), np.nan, np.float32)
    out[obs] = (col[obs] / tot[obs, None]).astype(np.float32)
    res = _dist(cor[inl], out[tid[inl]])
    return Combined(out, obs, gains, dropped, int(len(np.unique(fid[inl]))),
                    float(np.median(res)) if len(res) else float("nan"))


def _median(tid: np.ndarray, rgb: np.ndarray, w: np.ndarray, n: int) -> np.ndarray:
    """(n, 3) per texel the colour of its weighted lower median sample by luminance (NaN
    where none). `tid` sorted."""
    lum = rgb[:, 0] * 0.299 + rgb[:, 1] * 0.587 + rgb[:, 2] * 0.114
    # by texel, then luminance (1/16 level): `tid` is sorted, so a stable sort of the joint
    # integer key only reorders inside each texel's run (timsort: nearly linear)
    key = tid * 8192 + np.clip(lum * 16, 0, 8191).astype(np.int64)
    order = np.argsort(key, kind="stable")
    t, ww = tid[order], w[order]
    cum = np.cumsum(ww)
    start = np.searchsorted(t, t, side="left")
    base = np.where(start > 0, cum[np.maximum(start - 1, 0)], 0.0)
    total = np.bincount(t, ww, n)
    within = cum - base  # cumulative weight inside the group
    hit = within >= 0.5 * total[t] - 1e-12
    first = hit.copy()
    first[1:] &= ~(hit[:-1] & (t[1:] == t[:-1]))  # the first sample of a group past half
    out = np.full((n, 3), np.nan, np.float32)
    out[t[first]] = rgb[order[first]]
    return out


def _gains(rgb: np.ndarray, ref: np.ndarray, w: np.ndarray, fid: np.ndarray, nf: int,
           prev: np.ndarray) -> np.ndarray:
    """Per frame and channel g minimising Σ w (g·s − ref)² over the samples near the
    reference (after the previous gains), normalised to a weighted geometric mean of 1."""
    near = _dist(rgb * prev[fid].astype(np.float32), ref) < 40.0
    wn = w * near
    g = np.ones((nf, 3))
    count = np.bincount(fid, near.astype(np.float64), nf)
    for c in range(3):
        a, b = rgb[:, c].astype(np.float64), ref[:, c].astype(np.float64)
        num = np.bincount(fid, wn * a * b, nf)
        den = np.bincount(fid, wn * a * a, nf)
        g[:, c] = np.where((count >= 50) & (den > 0), num / np.maximum(den, 1e-9), 1.0)
    wt = np.where(count >= 50, np.bincount(fid, wn, nf), 0.0)
    if wt.sum() > 0:
        g /= np.exp((wt[:, None] * np.log(g)).sum(0) / wt.sum())
    return np.clip(g, 0.25, 4.0)


def _dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """RGB distance of (n, 3) rows (NaN where b is NaN)."""
    d = a - b
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])


#: samples the per-frame medians are taken over at most (an even subsample: a median of a
#: million is as good as of ten)
MEDIAN_SAMPLES = 1_000_000


def _per_frame_median(r: np.ndarray, fid: np.ndarray, nf: int) -> np.ndarray:
    step = max(1, len(r) // MEDIAN_SAMPLES)
    rs, fs = r[::step], fid[::step]
    order = np.argsort(fs, kind="stable")
    rs, fs = rs[order], fs[order]
    bounds = np.searchsorted(fs, np.arange(nf + 1))
    return np.array([float(np.median(rs[a:b])) if b > a else 0.0
                     for a, b in zip(bounds[:-1], bounds[1:], strict=True)])
