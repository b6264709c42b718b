"""TrInSeg's template filter without a network: a predicted instance mask is compared with
each template mask of its class, both centred on their centroids; the template is turned,
scaled and optionally mirrored to fit, and the best IoU is the instance's score.

Search: the template is first scaled to the mask's area; the turn starts from the angle
between the two masks' principal axes (and that plus 180°), is tried at ±8° and ±4° around
both and refined by ±2° and ±1° around the best; scales 0.9, 0.95, 1, 1.05 and 1.1 times the
area match; the mirror image of the template too unless mirror=False. Masks larger than
MAX_SIDE pixels are compared at a reduced size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_SIDE = 160
SCALES = (0.9, 0.95, 1.0, 1.05, 1.1)


@dataclass(frozen=True)
class Match:
    iou: float
    angle_deg: float  # the template's turn (counter-clockwise in the image, degrees)
    scale: float  # relative to the area match
    mirror: bool
    template: int  # index into the templates given


def _moments(m: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Centroid (x, y), principal-axis angle (degrees, image axes) and the radius of the
    farthest pixel from the centroid."""
    ys, xs = np.nonzero(m)
    c = np.array([xs.mean(), ys.mean()])
    dx, dy = xs - c[0], ys - c[1]
    angle = 0.5 * np.degrees(np.arctan2(2 * (dx * dy).mean(), (dx * dx).mean() - (dy * dy).mean()))
    return c, float(angle), float(np.sqrt((dx * dx + dy * dy).max()) + 1)


def _tight(m: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(m)
    return m[ys.min():ys.max() + 1, xs.min():xs.max() + 1]


class Prepared:
    """A mask cropped, shrunk to MAX_SIDE at most, with its moments."""

    def __init__(self, mask: np.ndarray, shrink: float | None = None) -> None:
        import cv2

        m = _tight(np.asarray(mask, bool))
        f = shrink if shrink is not None else min(1.0, MAX_SIDE / max(m.shape))
        if f < 1.0:
            m = cv2.resize(m.astype(np.uint8), (max(1, round(m.shape[1] * f)),
                                                max(1, round(m.shape[0] * f))),
                           interpolation=cv2.INTER_NEAREST).astype(bool)
        self.mask, self.factor = m, f
        self.area = float(m.sum())
        self.centre, self.angle, self.radius = _moments(m)


@dataclass
class _Fit:
    """The template on the target's canvas, centroid on centroid."""
    tp: Prepared
    target: np.ndarray  # the mask on a side x side canvas, its centroid at the centre
    centre: np.ndarray
    side: int
    s0: float  # the scale that matches the areas

    def iou(self, angle: float, scale: float) -> float:
        import cv2

        M = np.asarray(cv2.getRotationMatrix2D(
            (float(self.tp.centre[0]), float(self.tp.centre[1])), angle, self.s0 * scale),
            np.float64)
        M[:, 2] += self.centre - self.tp.centre
        warped = cv2.warpAffine(self.tp.mask.astype(np.uint8), M, (self.side, self.side),
                                flags=cv2.INTER_NEAREST).astype(bool)
        inter = np.logical_and(warped, self.target).sum()
        return float(inter / (warped.sum() + self.target.sum() - inter))


def match(mask: np.ndarray, templates: list[np.ndarray], mirror: bool = True) -> Match:
    """The best fit of any template to `mask` (both boolean images)."""

    if not np.asarray(mask).any():
        return Match(0.0, 0.0, 1.0, False, -1)
    target = Prepared(mask)
    best = Match(0.0, 0.0, 1.0, False, -1)
    for k, t in enumerate(templates):
        if not np.asarray(t).any():
            continue
        for flip in ((False, True) if mirror else (False,)):
            tm = np.fliplr(np.asarray(t, bool)) if flip else np.asarray(t, bool)
            tp = Prepared(tm)
            s0 = np.sqrt(target.area / max(tp.area, 1.0))
            side = int(2 * np.ceil(max(target.radius, tp.radius * s0 * max(SCALES))) + 3)
            ctr = np.array([side / 2, side / 2])
            canvas = np.zeros((side, side), np.uint8)
            off = np.round(ctr - target.centre).astype(int)
            h, w = target.mask.shape
            canvas[off[1]:off[1] + h, off[0]:off[0] + w] = target.mask
            tgt = canvas.astype(bool)

            # cv2 turns counter-clockwise for positive angles with y down: the axis angle
            # of the template moves by -angle
            base = tp.angle - target.angle
            fit = _Fit(tp, tgt, ctr, side, s0)
            scored = [(fit.iou(base + b + d, 1.0), base + b + d, 1.0) for b in (0.0, 180.0)
                      for d in (-8, -4, 0, 4, 8)]
            v, a0, _ = max(scored)
            fine = [(fit.iou(a0 + d, s), a0 + d, s) for d in (-2, -1, 0, 1, 2) for s in SCALES]
            v, a, s = max(fine)
            if v > best.iou:
                best = Match(v, float((a + 180) % 360 - 180), s, flip, k)
    return best
