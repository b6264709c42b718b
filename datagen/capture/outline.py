"""A posed model as one frame's camera sees it, drawn from its surface points: its outline
(z-buffer and filled silhouette over a crop of the image), the silhouette test against the
measured depth edges, and the band along its edges where a depth sensor could not have
measured it (label-icp's verification, datagen.capture.verify)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

EDGE_M = 0.01  # silhouette: just outside it the depth lies this far behind the model
EDGE_PX = 3  # silhouette: the ring tested outside it, pixels
CONFIRM_M = 0.01  # the measured depth agrees with the model within this
PLANE_M = 0.01  # within this of the support plane: the contact line (x 1.5)


@dataclass(frozen=True)
class EdgeBand:
    """Where a depth sensor loses an object at its depth edges: the viewpoints besides the
    colour camera that must also see a point for it to be measured (a structured-light
    sensor: its projector and its IR camera; active stereo: the second camera), as offsets
    along the camera's x axis (metres), and the occlusion test of one such viewpoint,
    `shadow(depth, fx, offset_m) -> mask of the pixels it cannot see` (label-icp passes
    datagen.scene.depth_noise's `shadow_band` and the offsets of its `xtion` model: the
    sensor model that makes synthetic depth is the one verification expects)."""

    shadow: Callable[[np.ndarray, float, float], np.ndarray]
    offsets_m: tuple[float, ...]


@dataclass
class ModelView:
    """A posed model in one frame, over the crop [y0:y0+h, x0:x0+w] of the image: `zbuf`
    the nearest model depth at each pixel a surface point lands on (1e6 elsewhere), `mask`
    the filled silhouette (the points splatted at their spacing, closed), `r` that splat
    radius (px) and `zfill` the nearest model depth within it (1e6 off the model)."""

    x0: int
    y0: int
    zbuf: np.ndarray
    mask: np.ndarray  # uint8 0/1
    r: int
    zfill: np.ndarray

    def crop(self, image: np.ndarray) -> np.ndarray:
        h, w = self.mask.shape
        return image[self.y0:self.y0 + h, self.x0:self.x0 + w]


def model_view(spacing: float, u: np.ndarray, v: np.ndarray, z: np.ndarray, K: np.ndarray,
               shape: tuple[int, int], pad: int) -> ModelView | None:
    """The view of the surface points at pixels (u, v), depth z (those in the image and
    facing the camera); None for fewer than 20 points. `pad`: pixels kept around them."""
    if len(u) < 20:
        return None
    h, w = shape
    x0, y0 = max(int(u.min()) - pad, 0), max(int(v.min()) - pad, 0)
    x1, y1 = min(int(u.max()) + pad + 1, w), min(int(v.max()) + pad + 1, h)
    zbuf = np.full((y1 - y0, x1 - x0), np.float32(1e6), np.float32)
    np.minimum.at(zbuf, (v - y0, u - x0), z.astype(np.float32))
    # splat radius: the sample spacing in pixels at the nearest depth
    r = int(np.clip(np.ceil(K[0, 0] * spacing / max(float(z.min()), 1e-3)), 1, 15))
    ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    splat = np.asarray(cv2.erode(np.asarray(cv2.dilate((zbuf < 1e5).astype(np.uint8), ker)),
                                 ker))
    outlines, _ = cv2.findContours(splat, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    mask = np.zeros_like(splat)
    cv2.drawContours(mask, outlines, -1, 1, thickness=-1)
    zfill = np.where(mask > 0, np.asarray(cv2.erode(zbuf, ker)), np.float32(1e6))
    return ModelView(x0, y0, zbuf, mask, r, zfill)


def silhouette(view: ModelView | None, depth: np.ndarray, plane: np.ndarray | None,
               T_world_cam: np.ndarray, K: np.ndarray,
               others: np.ndarray | None = None) -> tuple[int, int]:
    """(on an edge, tested) along the model's silhouette in one frame. Tested are the
    silhouette pixels where the measured depth agrees with the model's. Just outside (2 to
    EDGE_PX + 1 px), the depth is the object's edge where it is missing or lies more than
    EDGE_M behind the model; an occluder where nearer; the contact line where it is on the
    support plane (an object resting on the table has no depth edge there); else the
    measured surface runs on at the model's depth, unless it is the surface of an object
    already placed (`others`: their nearest depth per pixel of the image, inf where none;
    a marker lying against a box touches it as an object on the table touches the table).
    A tested pixel is on an edge with an edge
    within EDGE_PX + 1 px, and counts against the pose where only surface running on lies
    there (no occluder, no contact): the real object reaches beyond the model's outline,
    a pose slid or turned off it."""
    if view is None:
        return 0, 0
    mask, x0, y0, r = view.mask, view.x0, view.y0, view.r
    d_img = view.crop(depth)
    # the model's depth carried outwards: the nearest model depth within the ring's reach
    reach = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * (r + EDGE_PX) + 3,) * 2)
    zm_img = np.asarray(cv2.erode(view.zbuf, reach))
    sq = np.ones((3, 3), np.uint8)
    ring = np.asarray(cv2.dilate(mask, sq, iterations=EDGE_PX + 1)).astype(bool) & \
        ~np.asarray(cv2.dilate(mask, sq, iterations=1)).astype(bool)
    ry, rx = np.nonzero(ring & (zm_img < 1e5))
    zm, d = zm_img[ry, rx], d_img[ry, rx]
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
    if others is not None and runs_on.any():  # touching an object already placed
        touch = runs_on & (np.abs(view.crop(others)[ry, rx] - d) <= EDGE_M)
        moot |= touch
        runs_on &= ~touch

    def near(sel: np.ndarray) -> np.ndarray:
        m = np.zeros_like(mask)
        m[ry[sel], rx[sel]] = 1
        return np.asarray(cv2.dilate(m, sq, iterations=EDGE_PX + 1)).astype(bool)

    # the silhouette pixels where the measured depth agrees with the model's
    contour = mask.astype(bool) & ~np.asarray(cv2.erode(mask, sq)).astype(bool)
    cy, cx = np.nonzero(contour)
    dc = d_img[cy, cx]
    seen = (dc > 0) & (np.abs(dc - zm_img[cy, cx]) < CONFIRM_M)
    cy, cx = cy[seen], cx[seen]
    hit = near(edge)[cy, cx]
    miss = ~hit & near(runs_on)[cy, cx] & ~near(moot)[cy, cx]
    return int(hit.sum()), int(hit.sum() + miss.sum())


def unseeable(view: ModelView, scene: np.ndarray, fx: float, edges: EdgeBand) -> np.ndarray:
    """The model's pixels (bool, over the view's crop) the sensor could not have measured
    had the model been where it is: `scene` is the depth of the hypothesised scene over the
    crop (the model in front of what was measured, metres, 0 = none). Per viewpoint of
    `edges`: the pixels it cannot see, in the shadow that a nearer surface casts (another
    object, the model's own handle or rim: the band fx x offset x the jump in 1/z wide
    beside each depth edge, the one `depth_noise` leaves without depth).

    Measured on the real clips (bench/label_icp_real.py --terms): the band on the model's
    own side of its edges as well (where a sensor that registers depth into the colour
    image could spill the background onto the model's edge) took half the free-space
    evidence against poses slid 2 cm (a mustard bottle 0.48 -> 0.07) and none was needed
    to clear the true poses (0.01-0.02 without it): it is left out."""
    lost = np.zeros(scene.shape, bool)
    for b in edges.offsets_m:
        lost |= edges.shadow(scene, fx, b)
    return lost & (view.mask > 0)
