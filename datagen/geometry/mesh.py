"""Measures of a mesh."""

from __future__ import annotations

import numpy as np


def diameter(mesh) -> float:  # noqa: ANN001 - trimesh.Trimesh
    """The largest distance between two vertices (bop_toolkit's misc.calc_pts_diameter and
    models_info.json's `diameter`), in the mesh's unit; the farthest pair lies on the hull."""
    v = np.asarray(mesh.vertices, np.float64)
    try:
        hull = np.asarray(mesh.convex_hull.vertices, np.float64)
    except Exception:  # a flat mesh: every vertex  # noqa: BLE001
        hull = v
    d = 0.0
    for i in range(0, len(hull), 512):
        d = max(d, float(np.linalg.norm(hull[i:i + 512, None, :] - hull[None], axis=-1).max()))
    return d
