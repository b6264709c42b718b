"""What the measured frames say about a posed model: the evidence label-icp ranks and
gates its hypotheses by, over up to 12 frames spread over the capture.

A model point is tested in a frame where it faces the camera and is not hidden behind
nearer measured depth or behind an object already placed (a partial view is judged on what
could be seen). Points within 1 cm of the support plane count neither way (the table's own
depth confirms any pose that lies in it).

- coverage: of the tested points, the share the measured depth confirms within 1 cm,
  among those that are confirmed, seen through (below) or measured less than 1.5 cm
  behind the model where the sensor could have measured it. No evidence either way: a
  point in the band along the model's depth edges where the sensor loses it
  (datagen.capture.outline.unseeable: a structured-light sensor's projector and IR
  camera), and a surface measured behind it with missing depth or the model's own depth
  next to it;
- free space: the share of those points in front of which the sensor saw nothing but
  behind which it measured a surface more than 1.5 cm away, over a whole 7 x 7
  neighbourhood without a hole, outside that band, and not a surface of the model itself
  (the model floats where the sensor saw through: a bowl flipped or slid, a banana sunk
  into the table, an object pushed into its neighbour's place; past a bowl's or a mug's
  thin rim the sensor sees their own inside, which is no violation);
- silhouette: of the model's outline where the depth agrees with the model, the share
  with the object's edge just outside (where the real surface runs on past the outline,
  the pose is slid or turned off the object);
- colour: of the confirmed points seen in two frames or more, the share whose colour
  agrees across them (measured and reported, not used: see docs/usage.md).

confidence = coverage x (1 - free space) x silhouette (datagen.capture.register.Fit).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from datagen.capture.outline import (
    CONFIRM_M,
    EDGE_PX,
    PLANE_M,
    EdgeBand,
    ModelView,
    model_view,
    silhouette,
    unseeable,
)
from datagen.capture.reader import Capture
from datagen.capture.register import ModelCloud
from datagen.geometry.se3 import inv_T

FREE_M = 0.015  # free space: measured depth this far behind the model surface
COVERAGE_FRAMES = 12
COLOUR_TOL = 40.0  # colour agreement: every frame within this (0-255) of the median
NEAR_PX = 3  # free space: the neighbourhood (2 NEAR_PX + 1 square) measured behind
#: pixels kept around a model's view: the shadow of a nearer object may reach it from there
BAND_PAD_PX = 40


@dataclass
class Evidence:
    """What the measured frames say about a posed model (each a share of 0-1; see the
    module docstring). `colour` is None without two frames that see the same points."""
    coverage: float = 0.0
    free_space: float = 0.0
    silhouette: float = 1.0
    colour: float | None = None


@dataclass
class Frame:
    depth: np.ndarray  # metres
    near: np.ndarray  # the nearest depth within NEAR_PX (0 where any of it is missing)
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
            self._frames[f] = Frame(d, _min_filter(d, NEAR_PX),
                                    self.cap.read_rgb(f) if self.colour else None)
        return self._frames[f]


@dataclass
class Views:
    """What verification reads of a capture, once per run: the frames, the trajectory
    (T_world_cam), the support plane (a, b, c, d, world) and the depth sensor's edge band
    (None: a sensor that loses nothing at edges)."""

    cap: Capture
    poses: list[np.ndarray]
    frames: FrameCache
    plane: np.ndarray | None = None
    edges: EdgeBand | None = None

    def frame_ids(self) -> list[int]:
        n = len(self.cap)
        return sorted(set(np.linspace(0, n - 1, min(n, COVERAGE_FRAMES)).round().astype(int)))


@dataclass
class Occluders:
    """The objects already placed (model cloud, T_world_obj): per frame the nearest of
    their surfaces at each pixel (inf where none), drawn once per frame."""

    views: Views
    placed: list[tuple[ModelCloud, np.ndarray]] = field(default_factory=list)
    _zbuf: dict[int, np.ndarray | None] = field(default_factory=dict, repr=False)

    def zbuf(self, f: int) -> np.ndarray | None:
        if f not in self._zbuf:
            self._zbuf[f] = _draw(self.placed, self.views, f) if self.placed else None
        return self._zbuf[f]


def verify(mc: ModelCloud, T_world_obj: np.ndarray, views: Views,
           occluders: Occluders | None = None) -> Evidence:
    """The evidence for a pose in up to COVERAGE_FRAMES frames spread over the capture
    (the module docstring says what each share is). Model points within PLANE_M of the
    support plane are left out of all of them."""
    npts = len(mc.points)
    expected = np.zeros(npts, bool)
    confirmed = np.zeros(npts, bool)
    through = np.zeros(npts, bool)
    evidence = np.ones(npts, bool)
    if views.plane is not None:
        world = mc.points @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]
        evidence = np.abs(world @ views.plane[:3] + views.plane[3]) > PLANE_M
    cap, K = views.cap, views.cap.K
    edge_hits = edge_total = 0
    colours: list[tuple[np.ndarray, np.ndarray]] = []  # per frame: point index, colour
    for f in views.frame_ids():
        fr = views.frames.get(f)
        z, u, v, inside = _project(mc, inv_T(views.poses[f]) @ T_world_obj, views)
        uc, vc = u.clip(0, cap.width - 1), v.clip(0, cap.height - 1)
        d = np.where(inside, fr.depth[vc, uc], 0.0)
        zocc = occluders.zbuf(f) if occluders is not None else None
        # not hidden by nearer measured stuff, nor behind an object already placed
        seen = inside & evidence & (d > 0) & (d > z - CONFIRM_M)
        if zocc is not None:
            seen &= ~(zocc[vc, uc] < z - CONFIRM_M)
        ok = seen & (np.abs(d - z) < CONFIRM_M)
        view = model_view(mc.spacing, u[inside], v[inside], z[inside], K, fr.depth.shape,
                          max(2 * EDGE_PX + 16, BAND_PAD_PX if views.edges else 0))
        lost = _lost(view, u, v, fr.depth, zocc, K, views.edges)
        # seen through: the whole neighbourhood measured behind the model (at its
        # silhouette the pixel next door may be the background), where the sensor could
        # have measured the model, and not on the model's own surface
        behind = seen & (d > z + FREE_M)
        seen_through = _not_own(view, behind & ~lost & (fr.near[vc, uc] > z + FREE_M), u,
                                v, d)
        through |= seen_through
        # expected: confirmed, seen through, or measured at most FREE_M behind where the
        # sensor could have measured the model; a surface behind it with a hole or the
        # model's own depth next to it, or the model's own other surface, is no evidence
        expected |= ok | seen_through | (seen & ~behind & ~lost)
        confirmed |= ok
        hits, total = silhouette(view, fr.depth, views.plane, views.poses[f], K, zocc)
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


def _lost(view: ModelView | None, u: np.ndarray, v: np.ndarray, depth: np.ndarray,
          zocc: np.ndarray | None, K: np.ndarray, edges: EdgeBand | None) -> np.ndarray:
    """Per model point: whether it falls where the sensor could not have measured the
    model (outline.unseeable over the hypothesised scene: the model, and the objects
    already placed, in front of what was measured)."""
    out = np.zeros(len(u), bool)
    if view is None or edges is None:
        return out
    scene = view.crop(depth).astype(np.float64)
    if zocc is not None:
        occ = view.crop(zocc)
        scene = np.where(np.isfinite(occ) & ((scene <= 0) | (occ < scene)), occ, scene)
    model = view.zfill < 1e5
    scene = np.where(model & ((scene <= 0) | (scene > view.zfill - CONFIRM_M)), view.zfill,
                     scene)
    lost = unseeable(view, scene, float(K[0, 0]), edges)
    h, w = lost.shape
    cu, cv = u - view.x0, v - view.y0
    within = (cu >= 0) & (cv >= 0) & (cu < w) & (cv < h)
    out[within] = lost[cv[within], cu[within]]
    return out


def _not_own(view: ModelView | None, behind: np.ndarray, u: np.ndarray, v: np.ndarray,
             d: np.ndarray) -> np.ndarray:
    """`behind` without the points where the measured depth is the model's own visible
    surface a few pixels away (within CONFIRM_M of the range of the model's depth within
    NEAR_PX + the splat radius): past a bowl's or a mug's thin rim the sensor sees their
    own inside. Only a surface the model itself shows next to the point counts: the far
    wall of a cup seen through its flipped bottom, or the table under a slid box, is the
    model's own surface too, but one it hides there."""
    import cv2

    idx = np.flatnonzero(behind)
    if len(idx) == 0 or view is None:
        return behind
    model = view.zfill < 1e5
    k = 2 * (NEAR_PX + view.r) + 1
    ker = np.ones((k, k), np.uint8)
    far = np.asarray(cv2.dilate(np.where(model, view.zfill, 0).astype(np.float32), ker))
    h, w = model.shape
    cu, cv_ = u[idx] - view.x0, v[idx] - view.y0
    within = (cu >= 0) & (cv_ >= 0) & (cu < w) & (cv_ < h)
    own = np.zeros(len(idx), bool)
    own[within] = d[idx[within]] <= far[cv_[within], cu[within]] + CONFIRM_M
    out = np.zeros_like(behind)
    out[idx[~own]] = True
    return out


def _project(mc: ModelCloud, T_cam_obj: np.ndarray, views: Views
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(z, u, v, inside) of the model's surface points in a frame: depth, the pixel each
    falls in (rounded), and whether it faces the camera and lies inside the image."""
    cap, K = views.cap, views.cap.K
    p = mc.points @ T_cam_obj[:3, :3].T + T_cam_obj[:3, 3]
    z = p[:, 2]
    front = (z > 1e-3) & (((mc.normals @ T_cam_obj[:3, :3].T) * p).sum(1) < 0)
    u = np.round(K[0, 0] * p[:, 0] / np.maximum(z, 1e-6) + K[0, 2]).astype(np.int64)
    v = np.round(K[1, 1] * p[:, 1] / np.maximum(z, 1e-6) + K[1, 2]).astype(np.int64)
    return z, u, v, front & (u >= 0) & (v >= 0) & (u < cap.width) & (v < cap.height)


def _draw(placed: list[tuple[ModelCloud, np.ndarray]], views: Views, f: int) -> np.ndarray:
    """The nearest surface of the placed objects at each pixel of frame f (inf where
    none): their surface points facing the camera, splatted at their spacing."""
    cap, K = views.cap, views.cap.K
    zbuf = np.full((cap.height, cap.width), np.inf, np.float32)
    for mc, T_world_obj in placed:
        z, u, v, ok = _project(mc, inv_T(views.poses[f]) @ T_world_obj, views)
        view = model_view(mc.spacing, u[ok], v[ok], z[ok], K, zbuf.shape, 0)
        if view is None:
            continue
        h, w = view.mask.shape
        region = zbuf[view.y0:view.y0 + h, view.x0:view.x0 + w]
        np.minimum(region, np.where(view.zfill < 1e5, view.zfill, np.inf), out=region)
    return zbuf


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


def _min_filter(depth: np.ndarray, r: int) -> np.ndarray:
    """The nearest measurement within r pixels, 0 where any of them is missing (a hole
    near a point: the sensor lost something there, no evidence either way)."""
    import cv2

    d = np.where(depth > 0, depth, np.float32(0)).astype(np.float32)
    return cv2.erode(d, np.ones((2 * r + 1, 2 * r + 1), np.uint8))
