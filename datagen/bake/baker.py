"""Bake: texels on the surface (uvmap) -> per frame, what each frame sees of them (observe)
-> one robust colour per texel (combine) -> the unseen ones filled (fill) -> a texture image
and its observed mask, with the numbers of the report."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from datagen.bake.combine import combine
from datagen.bake.fill import fill_surface, push_pull
from datagen.bake.models import Model
from datagen.bake.observe import (
    ObserveConfig,
    Samples,
    Surface,
    allowed_region,
    cast_image,
    depth_edges,
    observe,
)
from datagen.bake.sources import Frame
from datagen.bake.uvmap import Layout, UvMesh, rasterise, surface_points, uv_mesh

log = logging.getLogger(__name__)


#: unseen texels filled from the nearest seen surface on a grid of this step, the rest by
#: push-pull from them (a 3D query per texel costs seconds at 2048²)
FILL_STEP = 4


@dataclass(frozen=True)
class BakeConfig:
    resolution: int = 2048
    observe: ObserveConfig = field(default_factory=ObserveConfig)


@dataclass
class Target:
    """One object being baked: its UV mesh, texels and their surface points (metres, the
    frame of the source's poses), and the samples gathered so far."""

    model: Model
    mesh: UvMesh
    layout: Layout
    surface: Surface
    samples: list[Samples] = field(default_factory=list)
    frames: list[int] = field(default_factory=list)  # frame numbers, one per samples entry


@dataclass
class Baked:
    model: Model
    mesh: UvMesh
    texture: np.ndarray  # (R, R, 3) uint8 RGB
    observed: np.ndarray  # (R, R) bool
    report: dict


def prepare(model: Model, cfg: BakeConfig) -> Target:
    um = uv_mesh(model.vertices, model.faces, model.uv, cfg.resolution)
    lay = rasterise(um.uv, um.faces, cfg.resolution)
    pts, nrm = surface_points(um, lay)
    pts = pts * model.scale + model.offset
    V = um.vertices * model.scale + model.offset
    tri = V[um.faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-20)
    starts = np.searchsorted(lay.face, np.arange(len(um.faces) + 1))
    surf = Surface(pts.astype(np.float32), nrm.astype(np.float32), tri.mean(1), fn, starts)
    return Target(model, um, lay, surf)


def gather(frames: Sequence[Frame], rgbs: Callable[[int], np.ndarray],
           models: dict[str, Model], targets: dict[str, Target], cfg: BakeConfig) -> None:
    """Every frame's samples of every target (one ray cast per frame, all its objects)."""
    placed = {k: (m.placed(), m.faces) for k, m in models.items()}
    for i, fr in enumerate(frames):
        meshes = [placed.get(k) for k in fr.objects]
        cast = cast_image(meshes, fr.poses, fr.K, fr.width, fr.height)
        edges = depth_edges(cast.z, cfg.observe.edge_px)
        if fr.depth_m is not None:
            edges |= depth_edges(fr.depth_m, cfg.observe.edge_px)
        rgb = rgbs(i)
        for k, key in enumerate(fr.objects):
            t = targets.get(key)
            if t is None:
                continue
            allowed = allowed_region(cast, k, fr.visible[k], fr.depth_m, cfg.observe, edges)
            s = observe(t.surface, fr.poses[k], k, cast, allowed, rgb, fr.depth_m, fr.K,
                        cfg.observe)
            t.samples.append(s)
            t.frames.append(fr.number)


def finish(t: Target, cfg: BakeConfig) -> Baked:
    """The texture of a target from its samples, and its report."""
    t0 = time.process_time()
    res = cfg.resolution
    lay = t.layout
    c = combine(t.samples, len(lay.index))
    r, col = np.divmod(lay.index, res)
    grid = (r % FILL_STEP == 0) & (col % FILL_STEP == 0)
    colour, filled = fill_surface(np.nan_to_num(c.colour), c.observed, t.surface.points,
                                   grid)
    tex = np.zeros((res * res, 3), np.float32)
    tex[lay.index] = colour
    known = np.zeros(res * res, bool)
    known[lay.index[c.observed | filled]] = True
    img = push_pull(tex.reshape(res, res, 3), known.reshape(res, res))
    observed = np.zeros(res * res, bool)
    observed[lay.index[c.observed]] = True
    # the filled texels smoothed over about the fill grid's step (no grid pattern shows)
    soft = cv2.GaussianBlur(img, (0, 0), FILL_STEP / 2)
    img = np.where(observed.reshape(res, res, 1), img, soft)
    area = _texel_area(t, res)
    ins = lay.inside
    share = float((area * c.observed)[ins].sum() / max(area[ins].sum(), 1e-30))
    used = sorted({t.frames[f] for f in range(len(t.samples))
                   if len(t.samples[f].texel) and f not in c.dropped})
    report = {
        "observed_share": round(share, 4),
        "frames_given": len(t.frames),
        "frames_used": c.frames_used,
        "frames_dropped": [t.frames[f] for f in c.dropped],
        "frames_seen": used,
        "disagreement_rgb": None if not np.isfinite(c.disagreement) else
        round(c.disagreement, 2),
        "gains": {str(t.frames[f]): [round(float(g), 4) for g in c.gains[f]]
                  for f in range(len(t.frames))},
        "uv": t.mesh.source,
        "resolution": res,
        "texels": int(len(lay.index)),
        "combine_cpu_s": round(time.process_time() - t0, 2),
    }
    return Baked(t.model, t.mesh, np.clip(np.rint(img), 0, 255).astype(np.uint8),
                 observed.reshape(res, res), report)


def _texel_area(t: Target, res: int) -> np.ndarray:
    """Surface area (m²) each texel stands for: its triangle's area over its UV area."""
    V = t.mesh.vertices * t.model.scale
    F = t.mesh.faces
    a3 = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    uv = t.mesh.uv[F] * res
    a, b = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    auv = 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    return (a3 / np.maximum(auv, 1e-12))[t.layout.face]
