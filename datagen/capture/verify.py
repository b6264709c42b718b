"""What the measured frames say about a posed model: the evidence label-icp ranks and
gates its hypotheses by, over up to 12 frames spread over the capture.

- coverage: of the model's surface that faces a camera and is not hidden behind something
  nearer in that frame's depth, the share the measured depth confirms within 1 cm; points
  within 1 cm of the support plane count neither way (the table's own depth confirms any
  pose that lies in it);
- free space: the share of those points in front of which the sensor saw nothing but
  behind which it measured a surface more than 1.5 cm away (the model floats where the
  sensor saw through: a bowl flipped or slid, a banana sunk into the table, an object
  pushed into its neighbour's place);
- silhouette: of the model's outline where the depth agrees with the model, the share
  with the object's edge just outside (where the real surface runs on past the outline,
  the pose is slid or turned off the object);
- colour: of the confirmed points seen in two frames or more, the share whose colour
  agrees across them (measured and reported, not used: see docs/usage.md).

confidence = coverage x (1 - free space) x silhouette (datagen.capture.register.Fit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datagen.capture.reader import Capture
from datagen.capture.register import ModelCloud
from datagen.geometry.se3 import inv_T

CONFIRM_M = 0.01  # coverage: measured depth within this of the model surface
FREE_M = 0.015  # free space: measured depth this far behind the model surface
PLANE_M = 0.01  # model points this close to the support plane are no evidence either way
COVERAGE_FRAMES = 12
EDGE_M = 0.01  # silhouette: just outside it the depth lies this far behind the model
EDGE_PX = 3  # silhouette: the ring tested outside it, pixels
COLOUR_TOL = 40.0  # colour agreement: every frame within this (0-255) of the median


@dataclass
class Evidence:
    """What the measured frames say about a posed model (each a share of 0-1; see the
    module docstring). `colour` is None without two frames that see the same points."""
    coverage: float = 0.0
    free_space: float = 0.0
    silhouette: float = 1.0
    colour: float | None = None


def verify(mc: ModelCloud, T_world_obj: np.ndarray, cap: Capture, poses: list[np.ndarray],
           frames_cache: FrameCache, plane: np.ndarray | None = None) -> Evidence:
    """The evidence for a pose in up to COVERAGE_FRAMES frames spread over the capture:
    of the model's surface facing some camera and not hidden behind nearer measured depth
    there, the share the measured depth confirms within CONFIRM_M (coverage) and the share
    where it measured a surface more than FREE_M *behind* the model (free space); of the
    model's silhouette where the measured depth agrees with the model, the share that lies
    on a depth edge (silhouette); of the confirmed points seen in two frames or more, the
    share whose colour agrees across those frames (colour). Model points within PLANE_M of
    the support `plane` (a, b, c, d, world) are left out of all of them."""
    n = len(cap)
    frames = sorted(set(np.linspace(0, n - 1, min(n, COVERAGE_FRAMES)).round().astype(int)))
    npts = len(mc.points)
    expected = np.zeros(npts, bool)
    confirmed = np.zeros(npts, bool)
    through = np.zeros(npts, bool)
    evidence = np.ones(npts, bool)
    if plane is not None:
        world = mc.points @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]
        evidence = np.abs(world @ plane[:3] + plane[3]) > PLANE_M
    K = cap.K
    edge_hits = edge_total = 0
    colours: list[tuple[np.ndarray, np.ndarray]] = []  # per frame: point index, colour
    for f in frames:
        fr = frames_cache.get(f)
        T = inv_T(poses[f]) @ T_world_obj
        p = mc.points @ T[:3, :3].T + T[:3, 3]
        nrm = mc.normals @ T[:3, :3].T
        z = p[:, 2]
        front = (z > 1e-3) & ((nrm * p).sum(1) < 0)
        u = np.round(K[0, 0] * p[:, 0] / np.maximum(z, 1e-6) + K[0, 2]).astype(np.int64)
        v = np.round(K[1, 1] * p[:, 1] / np.maximum(z, 1e-6) + K[1, 2]).astype(np.int64)
        inside = front & (u >= 0) & (v >= 0) & (u < cap.width) & (v < cap.height)
        d = np.zeros(len(z))
        d[inside] = fr.depth[v[inside], u[inside]]
        seen = inside & evidence & (d > 0) & (d > z - CONFIRM_M)  # not hidden by nearer stuff
        expected |= seen
        ok = seen & (np.abs(d - z) < CONFIRM_M)
        confirmed |= ok
        # seen through: the whole 7 x 7 neighbourhood measured behind the model (at its
        # silhouette the pixel next door may be the background: no evidence)
        uc, vc = u.clip(0, cap.width - 1), v.clip(0, cap.height - 1)
        through |= seen & (fr.near[vc, uc] > z + FREE_M)
        hits, total = _silhouette(mc, p, front & inside, u, v, fr, plane, poses[f], K)
        edge_hits, edge_total = edge_hits + hits, edge_total + total
        if fr.rgb is not None and ok.any():
            idx = np.flatnonzero(ok)
            colours.append((idx, fr.rgb[v[idx], u[idx]].astype(np.float32)))
    if expected.sum() < 50:  # the model is (almost) out of every view
        return Evidence(0.0, 0.0, 0.0, None)
    return Evidence(float(confirmed.sum() / expected.sum()),
                    float(through.sum() / expected.sum()),
                    1.0 if edge_total < 20 else edge_hits / edge_total,
                    _colour_agreement(colours, npts))


def _colour_agreement(colours: list[tuple[np.ndarray, np.ndarray]], n: int) -> float | None:
    """Of the points seen (and confirmed) in two frames or more, the share whose colour in
    every frame lies within COLOUR_TOL of their median colour over the frames (per channel,
    after each frame's colours are scaled to the same mean: auto exposure)."""
    if len(colours) < 2:
        return None
    stack = np.full((len(colours), n, 3), np.nan, np.float32)
    ref = np.concatenate([c for _, c in colours]).mean(0) + 1e-3
    for k, (idx, c) in enumerate(colours):
        stack[k, idx] = c * (ref / (c.mean(0) + 1e-3))
    count = np.isfinite(stack[..., 0]).sum(0)
    multi = count >= 2
    if multi.sum() < 50:
        return None
    s = stack[:, multi]
    med = np.nanmedian(s, axis=0)
    dev = np.nanmax(np.abs(s - med).max(-1), axis=0)
    return float((dev < COLOUR_TOL).mean())


def _silhouette(mc: ModelCloud, p: np.ndarray, vis: np.ndarray, u: np.ndarray,
                v: np.ndarray, fr: Frame, plane: np.ndarray | None, T_world_cam: np.ndarray,
                K: np.ndarray) -> tuple[int, int]:
    """(on an edge, tested) along the model's silhouette in one frame, drawn from its posed
    surface points (splatted at their spacing, closed, holes filled). Tested are the
    silhouette pixels where the measured depth agrees with the model's. Just outside (2 to
    EDGE_PX + 1 px), the depth is the object's edge where it is missing or lies more than
    EDGE_M behind the model; an occluder where nearer; the contact line where it is on the
    support plane (an object resting on the table has no depth edge there); else the
    measured surface runs on at the model's depth. A tested pixel is on an edge with an edge
    within EDGE_PX + 1 px, and counts against the pose where only surface running on lies
    there (no occluder, no contact): the real object reaches beyond the model's outline,
    a pose slid or turned off it."""
    import cv2

    if vis.sum() < 20:
        return 0, 0
    h, w = fr.depth.shape
    uu, vv, zz = u[vis], v[vis], p[vis, 2]
    pad = 2 * EDGE_PX + 16
    x0, y0 = max(int(uu.min()) - pad, 0), max(int(vv.min()) - pad, 0)
    x1, y1 = min(int(uu.max()) + pad + 1, w), min(int(vv.max()) + pad + 1, h)
    zbuf = np.full((y1 - y0, x1 - x0), np.float32(1e6), np.float32)
    np.minimum.at(zbuf, (vv - y0, uu - x0), zz.astype(np.float32))
    # splat radius: the sample spacing in pixels at the nearest depth
    r = int(np.clip(np.ceil(K[0, 0] * mc.spacing / max(float(zz.min()), 1e-3)), 1, 15))
    ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    splat = np.asarray(cv2.erode(np.asarray(cv2.dilate((zbuf < 1e5).astype(np.uint8), ker)),
                                 ker))
    outlines, _ = cv2.findContours(splat, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    mask = np.zeros_like(splat)
    cv2.drawContours(mask, outlines, -1, 1, thickness=-1)
    # the model's depth carried outwards: the nearest model depth within the ring's reach
    reach = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * (r + EDGE_PX) + 3,) * 2)
    zm_img = np.asarray(cv2.erode(zbuf, reach))
    sq = np.ones((3, 3), np.uint8)
    ring = np.asarray(cv2.dilate(mask, sq, iterations=EDGE_PX + 1)).astype(bool) & \
        ~np.asarray(cv2.dilate(mask, sq, iterations=1)).astype(bool)
    ry, rx = np.nonzero(ring & (zm_img < 1e5))
    zm, d = zm_img[ry, rx], fr.depth[ry + y0, rx + x0]
    edge = (d <= 0) | (d > zm + EDGE_M)  # the object's edge: a hole or the background
    moot = (d > 0) & (d < zm - EDGE_M)  # an occluder in front: no evidence
    runs_on = ~edge & ~moot
    if plane is not None and runs_on.any():  # the contact line with the table
        ray = np.stack([(rx + x0 - K[0, 2]) / K[0, 0], (ry + y0 - K[1, 2]) / K[1, 1],
                        np.ones(len(rx))], 1) * d[:, None]
        world = ray @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
        contact = runs_on & (np.abs(world @ plane[:3] + plane[3]) <= 1.5 * PLANE_M)
        moot |= contact
        runs_on &= ~contact

    def near(sel: np.ndarray) -> np.ndarray:
        m = np.zeros_like(mask)
        m[ry[sel], rx[sel]] = 1
        return np.asarray(cv2.dilate(m, sq, iterations=EDGE_PX + 1)).astype(bool)

    # the silhouette pixels where the measured depth agrees with the model's
    contour = mask.astype(bool) & ~np.asarray(cv2.erode(mask, sq)).astype(bool)
    cy, cx = np.nonzero(contour)
    dc = fr.depth[cy + y0, cx + x0]
    seen = (dc > 0) & (np.abs(dc - zm_img[cy, cx]) < CONFIRM_M)
    cy, cx = cy[seen], cx[seen]
    hit = near(edge)[cy, cx]
    miss = ~hit & near(runs_on)[cy, cx] & ~near(moot)[cy, cx]
    return int(hit.sum()), int(hit.sum() + miss.sum())


@dataclass
class Frame:
    depth: np.ndarray  # metres
    near: np.ndarray  # the nearest depth within 3 px (missing counts as far)
    rgb: np.ndarray | None


class FrameCache:
    """Per frame of a capture, what verify() reads: depth, its neighbourhood minimum, its
    and the colour image, computed once per run."""

    def __init__(self, cap: Capture, depth: dict[int, np.ndarray], colour: bool = True):
        self.cap, self.depth, self.colour = cap, depth, colour
        self._frames: dict[int, Frame] = {}

    def get(self, f: int) -> Frame:
        if f not in self._frames:
            if f not in self.depth:
                self.depth[f] = self.cap.read_depth(f)
            d = self.depth[f]
            self._frames[f] = Frame(d, _min_filter(d, 3),
                                    self.cap.read_rgb(f) if self.colour else None)
        return self._frames[f]


def _min_filter(depth: np.ndarray, r: int) -> np.ndarray:
    """The nearest measurement within r pixels (missing depth counts as far)."""
    import cv2

    d = np.where(depth > 0, depth, np.float32(1e6)).astype(np.float32)
    return cv2.erode(d, np.ones((2 * r + 1, 2 * r + 1), np.uint8))
