"""Camera views around the dropped objects."""

from __future__ import annotations

import numpy as np

from datagen.geometry.se3 import look_at, make_T
from datagen.scene.config import CameraLimits


def sample_camera(c: CameraLimits, target: np.ndarray, rng: np.random.Generator
                  ) -> tuple[np.ndarray, dict]:
    """T_world_cam looking at `target` (jittered) and the sampled yaw/pitch/distance/roll."""
    yaw = rng.uniform(*c.yaw_deg)
    pitch = rng.uniform(*c.pitch_deg)
    dist = rng.uniform(*c.distance)
    roll = rng.uniform(-c.roll_jitter_deg, c.roll_jitter_deg)
    look = target + rng.uniform(-c.target_jitter, c.target_jitter, 3)
    y, p = np.radians(yaw), np.radians(pitch)
    eye = look + dist * np.array([np.cos(p) * np.cos(y), np.cos(p) * np.sin(y), np.sin(p)])
    r = np.radians(roll)
    Rz = np.array([[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]])
    T = look_at(eye, look) @ make_T(Rz, np.zeros(3))
    return T, {"yaw_deg": float(yaw), "pitch_deg": float(pitch), "distance_m": float(dist),
               "roll_deg": float(roll)}
