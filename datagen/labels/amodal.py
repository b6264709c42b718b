"""Amodal extent of every object in a joint render, without rendering each object alone.

A pixel belongs to object i's amodal mask when object i would be drawn there if it were
alone. In the joint render that is known everywhere except where *something else* is drawn
in front: background pixels cannot hold object i (it would have been drawn), and pixels where
i is drawn are in its mask. So only the pixels of other bodies (objects, distractors, walls)
inside i's projected convex hull, and no farther than i's far side, need a test — one ray
each against i's mesh (open3d `RaycastingScene`, built once per model in the object frame).
The hit face gives the part, so part counts include self-occlusion by the object's other
parts, as in a render of the object alone.

This costs a few thousand rays per frame instead of one extra render per object.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from datagen.geometry.camera import project
from datagen.labels.instances import Amodal
from datagen.masks import Box, CropMask, tight_box
from datagen.o3d import load as load_open3d
from datagen.render.output import RenderOutput
from datagen.specs.load import ObjectModel


class AmodalCompleter:
    """Per-process cache of ray-casting scenes and hull vertices (one per loaded model)."""

    def __init__(self, threads: int = 1) -> None:
        self._scenes: dict[tuple[str, str], object] = {}
        self._hulls: dict[tuple[str, str], np.ndarray] = {}
        self.threads = threads  # one by default: worker processes already use every core

    def _scene(self, model: ObjectModel):  # noqa: ANN202 - open3d type
        key = (model.name, model.digest)
        if key not in self._scenes:
            o3d = load_open3d()

            s = o3d.t.geometry.RaycastingScene()
            s.add_triangles(o3d.core.Tensor(np.asarray(model.mesh.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(model.mesh.faces, np.uint32)))
            self._scenes[key] = s
        return self._scenes[key]

    def _hull(self, model: ObjectModel) -> np.ndarray:
        """Vertices of the convex hull: their projection bounds the mesh's projection."""
        key = (model.name, model.digest)
        if key not in self._hulls:
            try:
                self._hulls[key] = np.asarray(model.mesh.convex_hull.vertices)
            except Exception:  # degenerate (flat) meshes: fall back to every vertex
                self._hulls[key] = np.asarray(model.mesh.vertices)
        return self._hulls[key]

    def _extent(self, model: ObjectModel, T: np.ndarray, K: np.ndarray, w: int, h: int,
                window: Box | None = None) -> tuple[Box, np.ndarray | None, float] | None:
        """Where the mesh can project: a pixel box (datagen.masks convention) inside `window`
        (default: the image, (0, 0, w, h)), a mask over that box (the projected convex hull,
        dilated by a pixel; None = the whole box) and the largest z. None when it misses the
        window."""
        wx0, wy0, wx1, wy1 = window or (0, 0, w, h)
        v = self._hull(model) @ T[:3, :3].T + T[:3, 3]
        z_max = float(v[:, 2].max())
        if (v[:, 2] <= 1e-6).any():  # crosses the camera plane: test the whole window
            return (wx0, wy0, wx1, wy1), None, z_max
        uv = project(v, K)
        lo = np.floor(uv.min(0)).astype(int) - 1
        hi = np.ceil(uv.max(0)).astype(int) + 2
        u0, v0 = max(int(lo[0]), wx0), max(int(lo[1]), wy0)
        u1, v1 = min(int(hi[0]), wx1), min(int(hi[1]), wy1)
        if u0 >= u1 or v0 >= v1:
            return None
        poly = cv2.convexHull(np.round((uv - [u0, v0]) * 16).astype(np.int32))
        hull = np.zeros((v1 - v0, u1 - u0), np.uint8)
        cv2.fillConvexPoly(hull, poly, 1, cv2.LINE_8, 4)
        return (u0, v0, u1, v1), cv2.dilate(hull, np.ones((3, 3), np.uint8)) > 0, z_max

    def cast(self, model: ObjectModel, T: np.ndarray, K: np.ndarray, us: np.ndarray,
             vs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rays through pixel centres (us, vs) against the model at pose T (camera frame):
        (hit mask, z-depth of each hit, part index of each hit)."""
        o3d = load_open3d()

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

    def outside(self, model: ObjectModel, T: np.ndarray, K: np.ndarray, w: int, h: int
                ) -> tuple[np.ndarray, Box | None]:
        """The object's silhouette beyond the image, as BOP's calc_gt_info sees it (a render
        3x as wide and high with the image in its middle): (pixel count of each part
        outside the image, the box of those pixels or None when there are none). An object
        that crosses the camera plane counts only in the image."""
        n = len(model.parts)
        ext = self._extent(model, T, K, w, h, window=(-w, -h, 2 * w, 2 * h))
        if ext is None:
            return np.zeros(n, np.int64), None
        (u0, v0, u1, v1), region, _ = ext
        if region is None or u0 >= 0 and v0 >= 0 and u1 <= w and v1 <= h:
            return np.zeros(n, np.int64), None
        vs, us = np.nonzero(region)
        us, vs = us + u0, vs + v0
        beyond = (us < 0) | (vs < 0) | (us >= w) | (vs >= h)
        us, vs = us[beyond], vs[beyond]
        ok, _, parts = self.cast(model, T, K, us, vs)
        if not ok.any():
            return np.zeros(n, np.int64), None
        us, vs = us[ok], vs[ok]
        box = (int(us.min()), int(vs.min()), int(us.max()) + 1, int(vs.max()) + 1)
        return np.bincount(parts, minlength=n).astype(np.int64), box

    def widen(self, amodal: Sequence[Amodal], models: Sequence[ObjectModel],
              T_cam_objs: Sequence[np.ndarray], K: np.ndarray, w: int, h: int
              ) -> list[Amodal]:
        """Each silhouette with its pixels beyond the image (only objects whose projection
        leaves the image cost rays)."""
        return [a.widened(*self.outside(m, T, K, w, h))
                for a, m, T in zip(amodal, models, T_cam_objs, strict=True)]

    def depth_rule_visible(self, amodal: Amodal, model: ObjectModel, T: np.ndarray,
                           K: np.ndarray, depth_mm: np.ndarray, delta_mm: float) -> CropMask:
        """The visible mask as bop_toolkit estimates it from a depth image (visibility.py,
        mode bop19): a pixel of the object's in-image silhouette is visible where the
        object's distance is at most `delta_mm` behind the measured one, or where the depth
        image has no measurement. `depth_mm`: the depth image as stored (mm, 0 = none)."""
        m = amodal.mask.tight()
        if m.area == 0:
            return m
        x0, y0 = m.box[0], m.box[1]
        vs, us = np.nonzero(m.crop)
        ok, z, _ = self.cast(model, T, K, us + x0, vs + y0)
        d_im = depth_mm[vs + y0, us + x0].astype(np.float64)
        norm = np.hypot(np.hypot((us + x0 - K[0, 2]) / K[0, 0], (vs + y0 - K[1, 2]) / K[1, 1]),
                        1.0)  # distance = z-depth x |(x, y, 1)|, as misc.depth_im_to_dist_im
        d_model = np.zeros(len(us))
        d_model[ok] = z * 1000.0
        seen = (d_model > 0) & (((d_model - d_im) * norm <= delta_mm) | (d_im == 0))
        crop = np.zeros_like(m.crop)
        crop[vs[seen], us[seen]] = True
        return CropMask(crop, m.box, m.shape).tight()

    def settle_part_edges(self, out: RenderOutput, models: Sequence[ObjectModel],
                          T_cam_objs: Sequence[np.ndarray], K: np.ndarray) -> int:
        """Give every pixel on a boundary between two parts of an object (in `out.part`,
        in place) the part a ray through its centre hits. Where two parts meet, their
        triangles share edges at equal depth, and which one a rasterizer keeps can change
        with what it drew before (EGL on llvmpipe: 1-2 pixels a scene); the ray decides the
        same way every time. Returns the number of pixels that changed."""
        changed = 0
        for i, (m, T) in enumerate(zip(models, T_cam_objs, strict=True)):
            if len(m.parts) < 2:
                continue
            box = tight_box(out.instance == i + 1)
            if box is None:
                continue
            x0, y0, x1, y1 = box
            mine = out.instance[y0:y1, x0:x1] == i + 1
            part = out.part[y0:y1, x0:x1]  # a view: written in place
            edge = np.zeros_like(mine)
            for a, b, ea, eb in (
                    ((slice(None), slice(None, -1)), (slice(None), slice(1, None)),
                     (slice(None), slice(None, -1)), (slice(None), slice(1, None))),
                    ((slice(None, -1), slice(None)), (slice(1, None), slice(None)),
                     (slice(None, -1), slice(None)), (slice(1, None), slice(None)))):
                diff = mine[a] & mine[b] & (part[a] != part[b])
                edge[ea] |= diff
                edge[eb] |= diff
            vs, us = np.nonzero(edge)
            if not len(us):
                continue
            ok, _, parts = self.cast(m, T, K, us + x0, vs + y0)
            new = (parts + 1).astype(part.dtype)
            changed += int((part[vs[ok], us[ok]] != new).sum())
            part[vs[ok], us[ok]] = new
        return changed

    def complete(self, out: RenderOutput, models: Sequence[ObjectModel],
                 T_cam_objs: Sequence[np.ndarray], K: np.ndarray) -> list[Amodal]:
        """Amodal mask and per-part pixel counts of every instance of a joint render."""
        h, w = out.instance.shape
        result = []
        for i, (m, T) in enumerate(zip(models, T_cam_objs, strict=True)):
            n = len(m.parts)
            ext = self._extent(m, T, K, w, h)
            if ext is None:
                result.append(Amodal(CropMask.empty((h, w)), np.zeros(n, np.int64)))
                continue
            box, region, z_max = ext
            u0, v0, u1, v1 = box
            crop = out.instance[v0:v1, u0:u1] == i + 1
            counts = np.bincount(out.part[v0:v1, u0:u1][crop], minlength=n + 1)[1:]
            counts = counts.astype(np.int64)
            # anything else drawn (another object, a distractor, a wall) no farther than
            # this object's far side may hide it; where nothing is drawn it is not
            depth = out.depth[v0:v1, u0:u1]
            cand = ~crop & (depth > 0) & (depth <= z_max)
            if region is not None:
                cand &= region
            vs, us = np.nonzero(cand)
            if len(us):
                ok, _, parts = self.cast(m, T, K, us + u0, vs + v0)
                crop[vs[ok], us[ok]] = True
                counts += np.bincount(parts, minlength=n)
            result.append(Amodal(CropMask(crop, box, (h, w)).tight(), counts))
        return result
