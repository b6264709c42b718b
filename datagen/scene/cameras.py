"""Camera views around the objects on the table: uniform within the camera limits, or as a
person holds the YCB-Video camera (`camera.hold: ycbv`: distance and elevation from the
distribution fitted to real clips, datagen.scene.config.YCBV_*)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from datagen.geometry.camera import Camera
from datagen.geometry.se3 import inv_T, look_at, make_T
from datagen.scene.config import (
    YCBV_DISTANCE_LOG_SIGMA,
    YCBV_DISTANCE_M,
    YCBV_ELEVATION_DEG,
    YCBV_ELEVATION_SIGMA_DEG,
    CameraLimits,
)

if TYPE_CHECKING:
    from datagen.render.shading import ShadeScene

TRIES = 20  # camera draws before a view with a blocked line of sight is taken anyway
CLEAR = 0.15  # m: the line of sight may end this much before the look-at point


def _pose(look: np.ndarray, yaw: float, pitch: float, dist: float, roll: float) -> np.ndarray:
    y, p = np.radians(yaw), np.radians(pitch)
    eye = look + dist * np.array([np.cos(p) * np.cos(y), np.cos(p) * np.sin(y), np.sin(p)])
    r = np.radians(roll)
    Rz = np.array([[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]])
    return look_at(eye, look) @ make_T(Rz, np.zeros(3))


def _truncated_normal(u: float, mean: float, sigma: float, lo: float, hi: float) -> float:
    """The quantile u of a normal distribution truncated to [lo, hi] (inverse CDF: one
    uniform number per draw, as many as a uniform draw takes)."""
    from scipy.special import ndtr, ndtri

    a, b = ndtr((lo - mean) / sigma), ndtr((hi - mean) / sigma)
    return float(np.clip(mean + sigma * ndtri(a + u * (b - a)), lo, hi))


def draw_elevation_distance(c: CameraLimits, rng: np.random.Generator) -> tuple[float, float]:
    """(pitch deg, distance m): uniform within the limits, or (`hold: ycbv`) the real
    clips' distribution truncated to them; one number from `rng` each either way."""
    if c.hold != "ycbv":
        return float(rng.uniform(*c.pitch_deg)), float(rng.uniform(*c.distance))
    pitch = _truncated_normal(rng.random(), YCBV_ELEVATION_DEG, YCBV_ELEVATION_SIGMA_DEG,
                              *c.pitch_deg)
    lo, hi = np.log(c.distance)
    dist = _truncated_normal(rng.random(), float(np.log(YCBV_DISTANCE_M)),
                             YCBV_DISTANCE_LOG_SIGMA, float(lo), float(hi))
    return pitch, float(np.exp(dist))


def _clear(scene: ShadeScene, T: np.ndarray, look: np.ndarray) -> bool:
    """The eye sees the look-at point: the first surface on the way is a labelled object
    or lies within CLEAR of the point (the table, clutter around the objects)."""
    eye = T[:3, 3]
    t, tag = scene.first_hit(eye, look)
    return bool(tag > 0 or t >= np.linalg.norm(look - eye) - CLEAR)


def sample_camera(c: CameraLimits, target: np.ndarray, rng: np.random.Generator,
                  scene: ShadeScene | None = None, cam: Camera | None = None,
                  share: tuple[float, float] | None = None) -> tuple[np.ndarray, dict]:
    """T_world_cam looking at `target` (jittered) and the sampled yaw/pitch/distance/roll.

    With a shading `scene` (the one the view is rendered from), a view whose line of sight
    is blocked (behind a shelf, outside the room) is drawn again (up to TRIES times). With
    `share` and `cam` too, the distance is then set (within `c.distance`) so that labelled
    objects cover a share of the image drawn uniformly from `share`: measured on a coarse
    ray grid, scaled by distance squared, twice."""
    for _ in range(TRIES):
        yaw = rng.uniform(*c.yaw_deg)
        pitch, dist = draw_elevation_distance(c, rng)
        roll = rng.uniform(-c.roll_jitter_deg, c.roll_jitter_deg)
        look = target + rng.uniform(-c.target_jitter, c.target_jitter, 3)
        T = _pose(look, yaw, pitch, dist, roll)
        if scene is None or _clear(scene, T, look):
            break
    info = {"yaw_deg": float(yaw), "pitch_deg": float(pitch), "distance_m": float(dist),
            "roll_deg": float(roll)}
    if scene is not None and share is not None and cam is not None:
        want = float(rng.uniform(*share))
        info["object_share_target"] = want
        for _ in range(2):
            now = scene.tag_share(cam, inv_T(T))
            if now <= 0:
                break
            d = float(np.clip(dist * np.sqrt(now / want), *c.distance))
            T2 = _pose(look, yaw, pitch, d, roll)
            if not _clear(scene, T2, look):
                break
            T, dist = T2, d
        info["distance_m"] = float(dist)
    return T, info
