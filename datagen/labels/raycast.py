"""Labels without a renderer: rays through pixel centres cast against each object's mesh.

For labels no RGB is needed. Each object is cast alone, inside the pixels its convex hull
projects to: the hits are its amodal mask (the object as if alone), the hit faces give its
parts directly, and the hit distances are z-depths (rays (x, y, 1) in the camera frame). The
joint labels keep, per pixel, the nearest object (a z-buffer over the objects). The pixel
convention is OpenCV's (pixel centres at integer image coordinates), as pybullet's renders
with datagen's projection; tests hold the two to IoU >= 0.999.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from datagen.labels.amodal import AmodalCompleter
from datagen.labels.instances import Amodal
from datagen.masks import CropMask
from datagen.render.output import RenderOutput
from datagen.specs.load import ObjectModel


def ray_threads() -> int:
    """Threads for ray casting: the process's share of the cores (pool workers get
    LP_NUM_THREADS = cores // workers, run.runner.share_cores), else every core."""
    return max(1, int(os.environ.get("LP_NUM_THREADS") or os.cpu_count() or 1))


class RayLabeler(AmodalCompleter):
    """Joint labels and amodal masks of objects at poses in the camera frame (one cached
    ray-casting scene per model, in the object frame)."""

    def __init__(self, threads: int | None = None) -> None:
        super().__init__(threads or ray_threads())

    def label(self, models: Sequence[ObjectModel], T_cam_objs: Sequence[np.ndarray],
              K: np.ndarray, width: int, height: int
              ) -> tuple[RenderOutput, list[Amodal]]:
        """(the joint labels as a render without RGB: instance, part, z-depth; each object's
        amodal extent)."""
        shape = (height, width)
        depth = np.full(shape, np.inf, np.float32)
        instance = np.zeros(shape, np.uint8 if len(models) < 255 else np.int32)
        part = np.zeros(shape, instance.dtype)
        amodal = []
        for i, (m, T) in enumerate(zip(models, T_cam_objs, strict=True)):
            n = len(m.parts)
            ext = self._extent(m, T, K, width, height)
            if ext is None:
                amodal.append(Amodal(CropMask.empty(shape), np.zeros(n, np.int64)))
                continue
            box, region, _ = ext
            x0, y0, x1, y1 = box
            if region is None:
                region = np.ones((y1 - y0, x1 - x0), bool)
            vs, us = np.nonzero(region)
            ok, z, parts = self.cast(m, T, K, us + x0, vs + y0)
            # the rays went row by row over the region: the hits in that order fill the
            # crop's True pixels in (row-major) boolean indexing
            crop = np.zeros(region.shape, bool)
            crop[region] = ok
            amodal.append(Amodal(CropMask(crop, box, shape).tight(),
                                 np.bincount(parts, minlength=n).astype(np.int64)))
            zc = np.full(region.shape, np.inf, np.float32)
            zc[crop] = z
            win = (slice(y0, y1), slice(x0, x1))  # views: written in place
            nearer = zc < depth[win]
            depth[win][nearer] = zc[nearer]
            instance[win][nearer] = i + 1
            pc = np.zeros(region.shape, part.dtype)
            pc[crop] = parts + 1
            part[win][nearer] = pc[nearer]
        depth[~np.isfinite(depth)] = 0.0
        rgb = np.zeros((0, 0, 3), np.uint8)  # no image: labels only
        return RenderOutput(rgb, depth, instance, part), amodal
