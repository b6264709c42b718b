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
from datagen.render.pybullet_backend import RenderOutput
from datagen.specs.load import ObjectModel


def ray_threads() -> int:
    """Threads for ray casting: the process's share of the cores (pool workers get
    LP_NUM_THREADS = cores // workers, run.runner.share_cores), else every core."""
    return max(1, int(os.environ.get("LP_NUM_THREADS") or os.cpu_count() or 1))


class RayLabeler(AmodalCompleter):
    """Joint labels and amodal masks of objects at poses in the camera frame (one cached
    ray-casting scene per model, in the object frame)."""

    def __init__(self, threads: int | None = None) -> None:
        super().__init__()
        self.threads = threads or ray_threads()

    def cast(self, model: ObjectModel, T: np.ndarray, K: np.ndarray, us: np.ndarray,
             vs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rays through pixel centres (us, vs): (hit mask, z-depth of each hit, part index
        of each hit)."""
        import open3d as o3d

        R, t = T[:3, :3], T[:3, 3]
        # the ray (x, y, 1) of the camera frame, x = (u - cx) / fx, y = (v - cy) / fy, in the
        # object frame: (u, v, 1) @ M with the rows of M a = R^T e_x / fx, b = R^T e_y / fy,
        # c = R^T e_z - a cx - b cy (R's rows are R^T's columns)
        a, b = R[0] / K[0, 0], R[1] / K[1, 1]
        M = np.stack([a, b, R[2] - a * K[0, 2] - b * K[1, 2]]).astype(np.float32)
        uv1 = np.empty((len(us), 3), np.float32)
        uv1[:, 0], uv1[:, 1], uv1[:, 2] = us, vs, 1.0
        rays = np.empty((len(us), 6), np.float32)
        rays[:, :3] = -R.T @ t  # the camera centre in the object frame
        np.matmul(uv1, M, out=rays[:, 3:])
        hit = self._scene(model).cast_rays(o3d.core.Tensor(rays), nthreads=self.threads)
        z = hit["t_hit"].numpy()
        ok = np.isfinite(z)
        return ok, z[ok], model.face_part[hit["primitive_ids"].numpy()[ok]]

    def label(self, models: Sequence[ObjectModel], T_cam_objs: Sequence[np.ndarray],
              K: np.ndarray, width: int, height: int
              ) -> tuple[RenderOutput, list[Amodal]]:
        """(the joint labels as a render without RGB: instance, part, z-depth; each object's
        amodal extent)."""
        shape = (height, width)
        depth = np.full(height * width, np.inf, np.float32)  # flat: index v * width + u
        instance = np.zeros(height * width, np.uint8 if len(models) < 255 else np.int32)
        part = np.zeros(height * width, instance.dtype)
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
            us += x0
            vs += y0
            ok, z, parts = self.cast(m, T, K, us, vs)
            us, vs = us[ok], vs[ok]
            crop = np.zeros((y1 - y0, x1 - x0), bool)
            crop[vs - y0, us - x0] = True
            amodal.append(Amodal(CropMask(crop, box, shape).tight(),
                                 np.bincount(parts, minlength=n).astype(np.int64)))
            flat = vs * width + us
            nearer = z < depth[flat]
            flat = flat[nearer]
            depth[flat] = z[nearer]
            instance[flat] = i + 1
            part[flat] = parts[nearer] + 1
        depth[~np.isfinite(depth)] = 0.0
        rgb = np.zeros((0, 0, 3), np.uint8)  # no image: labels only
        return RenderOutput(rgb, depth.reshape(shape), instance.reshape(shape),
                            part.reshape(shape)), amodal
