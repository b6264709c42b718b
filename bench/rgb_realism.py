"""Real Xtion colour frames next to datagen's renders of the same objects at the same poses.

For frames of ../shared/data/ycbv_real (2 clips, 640x480, YCB-Video's Asus Xtion colour) the
scene is rebuilt from the dataset: the real meshes at the GT poses and the table a RANSAC
plane of the real depth (as bench/depth_realism.py), the table's extent and the floor's
height as the real depth and colour show them (`real_room`). Around the objects the
background is drawn as `render` draws a PR scene, with the same code, from a fixed seed
per frame: one of its rooms (`draw_room`: furniture, walls, floor), fitted to the real
table and floor (`real_sized`), and PR lights. The table is `render`'s plain board
(`melamine`, with sheets of paper half of the time) and the floor its carpet, as the real
ones are (a plain dark desk and a plain white board; carpet), each tinted per channel so
that its median is the real surface's median colour without the camera's cast (`uncast`).
`render`'s clutter (count and kinds from its defaults, a monitor among them) is placed by
`placement.place_clutter` as `render` places it after the objects, on the part of the
table in view, but without the physics drop: the real objects stand in the physics world
at their GT poses set onto the table, and clutter keeps its gap from them; a piece whose
image would cover a real object's pixels is left out (the real frame shows the objects
unhidden); then `render`'s floor clutter. Each frame is drawn by the ray caster as
`render` draws it for each camera model (`rgb_sensor.drawn_lighting`: for `xtion` at the
exposure that keeps white at the objects under the drawn image's white) and passed through
`--rgb-sensor none` (the image as drawn) and `xtion`. The same statistics are taken of the
real frame and of ours (`image_stats` below):

- noise: the luminance residual (image minus its 5x5 mean) in 16 x 16 blocks without clipped
  pixels or label edges; per clip and block-mean bin, the flattest blocks' std (real
  surfaces have print and grain, the flattest are noise; `frame_noise`); each clip is
  drawn in its own camera state (`ROOM_EXPOSURE`: the noise grows with the gain); the
  residual's correlation at 1/2/4 px (along rows and columns) and its chroma share (the
  variance of Cb and Cr over that of Y, Cb, Cr: BT.601) in those blocks;
- edge width: the 10-90 % rise of luminance across object silhouettes against the
  background, along the silhouette's normal (found within 6 px of the label's edge: the
  dataset's poses are off by a few pixels), median over profiles with 40+ levels of
  contrast;
- object lightness and saturation: Lab L and chroma sqrt(a^2 + b^2) (OpenCV 8-bit scale)
  of each object's pixels (mask eroded by 3 px), median per object, mean over objects;
- clipped: share of pixels with a channel at 254 or more, of all and of object pixels;
- colour cast: the grey-world balance, mean linear R/G and B/G over the frame;
- background Laplacian variance: variance of the grey image's Laplacian off the objects.

    .venv/bin/python bench/rgb_realism.py [--frames 10] [--bake-frames 1-10]
        [--figure docs/images/rgb_real_vs_xtion.png]

The target is each statistic within 25 % of real. `--bake-frames 1-10` bakes the objects'
textures from those frames of each clip (`datagen bake-textures`, cached as
bench/sim2real.py caches it) and measures the other frames: print and colour are then what
the real camera saw, so the object rows measure the light and the camera (docs/usage.md:
what it showed of PR's light, and why that was not changed). Without it the
objects carry their specs' flat colours, and the object rows measure those too. The noise
rows read the flattest blocks of the frame, most of them on the table: with one of
render's grained, planked or speckled tables they measured the table as much as the camera
(the real tables are plain), hence the plain board here. `--verbose` prints each frame's
surfaces, clutter and camera state.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
from depth_realism import ransac_plane, read_frame  # the depth bench's plane, frames

from datagen.geometry.camera import Camera
from datagen.geometry.se3 import inv_T, make_T, rot_z
from datagen.jobs.render import floor_clutter
from datagen.render.lighting import TO_LINEAR
from datagen.render.materials import Material, solid
from datagen.scene import placement, rgb_sensor
from datagen.scene.config import RenderConfig
from datagen.scene.environments import Room, draw_room, environment_boxes, furniture_boxes
from datagen.scene.lights import pr_lighting
from datagen.scene.looks import (
    add_environment,
    add_object,
    clutter_materials,
    env_materials,
    pr_materials,
)
from datagen.scene.world import setup

ROOT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ycbv_real"


def real_frames(per_clip: int, skip: frozenset[int] = frozenset()):  # noqa: ANN201
    """Every `20 // per_clip`-th frame of each clip (of those not numbered in `skip`: the
    frames textures were baked from): rgb, label (class map), K, poses
    (T_cam_obj per object), class names, T_cam_world (z up from the table plane, origin
    under the objects, x along the table's edges) and the room as the real depth and colour
    show it (`real_room`)."""

    classes = (ROOT / "classes.txt").read_text().split()
    rng = np.random.default_rng(0)
    for video in sorted((ROOT / "data").iterdir()):
        metas = [p for p in sorted(video.glob("*-meta.mat"))
                 if int(p.name.removesuffix("-meta.mat")) not in skip]
        for meta_path in metas[::max(1, len(metas) // per_clip)][:per_clip]:
            meta, K, depth, label, rgb = read_frame(meta_path)
            idx = meta["cls_indexes"].ravel().astype(int)
            poses = [make_T(meta["poses"][:, :3, k], meta["poses"][:, 3, k])
                     for k in range(len(idx))]
            v, u = np.indices(depth.shape)
            rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1],
                             np.ones_like(depth)], -1)
            bg = (depth > 0) & (label == 0)
            pl = ransac_plane((rays * depth[..., None])[bg][::7], rng)
            n, d = pl[:3], float(pl[3])
            if d > 0:  # the camera (origin) on the plane's positive side: z up toward it
                n, d = -n, -d
            centre = np.mean([T[:3, 3] for T in poses], axis=0)
            origin = centre - (n @ centre - d) * n
            x = np.array([1.0, 0.0, 0.0]) - n[0] * n
            x /= np.linalg.norm(x)
            R = np.stack([x, np.cross(n, x), n], 1)  # world axes in the camera frame
            frame = meta_path.name.removesuffix("-meta.mat")
            fr = {"name": f"{video.name}/{frame}", "rgb": rgb, "label": label,
                  "K": K, "poses": poses, "names": [classes[i - 1] for i in idx]}
            fr.update(real_room(rgb, label, rays * depth[..., None], K, R, origin))
            yield fr


def real_room(rgb: np.ndarray, label: np.ndarray, P: np.ndarray, K: np.ndarray,
              R: np.ndarray, origin: np.ndarray) -> dict:
    """The real frame's table and floor from its depth (P: camera-frame points, 0 where
    the depth is missing) and colour, in a world frame (R: world axes in the camera frame,
    z the table's normal; `origin` on the table):

    - the table: the points within 2 cm of the table plane as smooth as the table next to
      the objects (their 25 px ring; the grey level's std over 9 x 9 under twice the
      ring's median + 3: YCB-Video's white board lies on a carpet, both on the plane),
      its connected regions next to the objects (which can split it); its median colour;
    - the world's x axis turned along the table's edges (the region's minimum-area
      rectangle on the plane), and the rectangle (x0, y0, x1, y1) of its points (0.5-99.5
      percentiles); a side where the image shows no floor 3 cm past it (10 of 50 points
      along it) is not an edge: the table goes on 1 m beyond it (out of view, or under
      the keyboard and monitor); with under 500 table points in view, a 2 m table in the
      real table's plane and the background's median colour;
    - the floor: the points more than 5 cm below the table's top (a desk), or where there
      are not 2000 of them the rough points on its plane (a board lying on the floor: its
      top 1.5 cm above it); the floor's height (median; None where fewer than 2000
      points) and median colour.

    Returns T_cam_world, table_rgb (0..1), table (rectangle), table_seen (the rectangle
    before extending it), floor_z, floor_rgb."""
    h, w = label.shape
    f, c = K[[0, 1], [0, 1]], K[:2, 2]
    W = (P - origin) @ R  # world coordinates (R orthonormal)
    valid = P[..., 2] > 0
    bg = valid & (label == 0)
    z = W[..., 2]
    plane = bg & (np.abs(z) < 0.02)
    objs = (label > 0).astype(np.uint8)
    ring = (cv2.dilate(objs, np.ones((51, 51), np.uint8)) > 0) & ~(objs > 0) & plane
    if ring.sum() < 50:
        ring = plane if plane.any() else bg
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
    tex = np.sqrt(np.maximum(cv2.blur(grey * grey, (9, 9)) - cv2.blur(grey, (9, 9)) ** 2, 0))
    # as smooth as the table next to the objects
    smooth = tex < 2 * np.median(tex[ring]) + 3 if ring.any() else np.zeros_like(plane)
    table = plane & smooth
    table_u8 = cv2.morphologyEx(table.astype(np.uint8), cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    count, comp = cv2.connectedComponents(table_u8)
    hits = np.bincount(comp[ring & (table_u8 > 0)], minlength=count)
    hits[0] = 0
    if hits.any():  # the regions next to the objects (objects can split the table)
        table = np.isin(comp, np.nonzero(hits >= 0.1 * hits.max())[0])
    if table.sum() < 500:  # too little table in view to measure: render's room as drawn
        colour = np.median(rgb[bg], 0) / 255.0 if bg.any() else np.full(3, 0.5)
        return {"T_cam_world": make_T(R, origin), "table_rgb": colour,
                "table": np.array([-1.0, -1.0, 1.0, 1.0]),
                "table_seen": np.array([-0.3, -0.3, 0.3, 0.3]), "floor_z": None,
                "floor_rgb": None}
    xy = W[..., :2][table]
    (_, _), (_, _), angle = cv2.minAreaRect(xy[::5].astype(np.float32))
    Rz = rot_z(np.deg2rad(angle))
    R2 = R @ Rz
    W2 = W @ Rz  # the same points with the turned x and y
    xy = W2[..., :2][table]
    lo, hi = np.percentile(xy, 0.5, 0), np.percentile(xy, 99.5, 0)
    rect = np.array([lo[0], lo[1], hi[0], hi[1]])
    seen_rect = rect.copy()
    floor = bg & (z < -0.05)  # a floor below a desk
    desk = floor.sum() >= 2000
    if not desk:  # or a floor the table lies on (a board on a carpet): on the plane, rougher
        floor = bg & (np.abs(z) < 0.03) & ~smooth & ~(cv2.dilate(
            table.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0)
    near_floor = cv2.dilate(floor.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    for k in range(4):  # a side where the image shows no floor just past it goes on
        axis, out = k % 2, (1.0 if k >= 2 else -1.0)
        pts = np.zeros((50, 3))
        pts[:, axis] = seen_rect[k] + 0.03 * out
        pts[:, 1 - axis] = np.linspace(seen_rect[1 - axis], seen_rect[3 - axis], 50)
        cam = pts @ R2.T + origin
        uv = np.round(cam[:, :2] / np.maximum(cam[:, 2:], 1e-6) * f + c).astype(int)
        inside = (cam[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (
            uv[:, 1] < h)
        if near_floor[uv[inside, 1], uv[inside, 0]].sum() < 10:
            rect[k] += out
    floor_z, floor_rgb = None, None
    if floor.sum() >= 2000:
        floor_z = float(np.median(z[floor])) if desk else -0.015
        floor_rgb = np.median(rgb[floor], 0) / 255.0
    return {"T_cam_world": make_T(R2, origin), "table_rgb": np.median(rgb[table], 0) / 255.0,
            "table": rect, "table_seen": seen_rect, "floor_z": floor_z,
            "floor_rgb": floor_rgb}


def uncast(rgb: np.ndarray | None) -> np.ndarray | None:
    """A real frame's colour (display 0..1) without the camera's colour cast
    (`ColourSensor.cast`, linear): the surface colour that `xtion` gives back as `rgb`.
    Tinting with the captured colour itself would put the cast on twice."""
    if rgb is None:
        return None
    lin = np.power(np.clip(np.asarray(rgb, np.float64), 0, 1), 2.2)
    return np.power(np.clip(lin / np.asarray(rgb_sensor.XTION.cast), 0, 1), 1 / 2.2)


def uncast_texture(m: Material) -> Material:
    """A texture baked from the real clips (`--bake-frames`) holds the real camera's pixels,
    its colour cast included: drawn as it is and passed through `xtion`, the cast would be
    put on twice, so it is taken off as the tables' colours are (`uncast`). Materials
    without an image (the specs' flat colours) are not camera pixels and stay."""
    if m.image is None:
        return m
    img = uncast(np.asarray(m.image, np.float64) / 255.0)
    return dataclasses.replace(m, image=(np.asarray(img) * 255.0 + 0.5).astype(np.uint8))


def tinted(m: Material, rgb: np.ndarray) -> Material:
    """`m` with its image scaled per channel (display values) so that its median is `rgb`
    (0..1): the real table's colour with the surface's own detail kept."""
    if m.image is None:
        return solid(rgb, m.roughness, m.specular, m.name)
    med = np.maximum(np.median(m.image.reshape(-1, 3), 0), 1.0)
    img = np.clip(m.image * (np.asarray(rgb) * 255.0 / med), 0, 255) + 0.5
    return dataclasses.replace(m, image=img.astype(np.uint8))


def clutter_around(ctx, objs: list, poses: list, room, fr: dict,  # noqa: ANN001
                   rng: np.random.Generator) -> list[tuple]:
    """`render`'s clutter of a PR scene (its count and kinds drawn as `work` draws them),
    placed as `placement.place` places it after the objects but not settled (no drop): the
    real objects stand in the physics world at their GT poses, lowered or raised onto the
    table (their footprints), and every piece keeps GAP from them. A piece whose image
    would cover a real object's pixels (its hull projected into the real camera) is left
    out: the real frame shows the objects unhidden. The pieces go on the part of the table
    the real frame shows (`real_room`'s table_seen), as the real clutter is in view. Then
    `render`'s floor clutter."""
    cfg = ctx.cfg
    nc = int(rng.integers(cfg.clutter_per_scene[0], cfg.clutter_per_scene[1] + 1))
    kinds = {m.name: m for m in ctx.clutter}
    pool = [kinds[f"clutter_{n}"] for n in cfg.clutter_kinds]
    clutter = [pool[int(k)] for k in rng.integers(0, len(pool), nc)]
    ph = ctx.physics
    bodies, area = ph.start(objs, clutter, room.table)
    area = np.asarray(fr["table_seen"]) + [0.03, 0.03, -0.03, -0.03]  # in view, as real
    pl = placement.Placer(ph, bodies, rng)
    for k, (m, T) in enumerate(zip(objs, poses, strict=True)):
        on = T.copy()
        hull = np.asarray(m.mesh.convex_hull.vertices) @ T[:3, :3].T + T[:3, 3]
        on[2, 3] += placement.LIFT - hull[:, 2].min()
        ph.set_pose(bodies[k], m, on)
        pl.placed.append(k)
        pl.T[k] = on
    left = placement.place_clutter(pl, clutter, len(objs), area)
    h, w = fr["label"].shape
    seen = cv2.dilate((fr["label"] > 0).astype(np.uint8), np.ones((9, 9), np.uint8))
    out = []
    for c, m in enumerate(clutter):
        k = len(objs) + c
        if k in left:
            continue
        T_cam = fr["T_cam_world"] @ pl.T[k]
        pts = np.asarray(m.mesh.convex_hull.vertices) @ T_cam[:3, :3].T + T_cam[:3, 3]
        if pts[:, 2].min() > 0.05:
            uv = (pts[:, :2] / pts[:, 2:]) * fr["K"][[0, 1], [0, 1]] + fr["K"][:2, 2]
            poly = np.zeros((h, w), np.uint8)
            cv2.fillConvexPoly(poly, cv2.convexHull(uv.astype(np.int32)), 1)
            if (poly & seen).any():
                continue
        out.append((m, pl.T[k]))
    return out + floor_clutter(ctx, room, rng)


def real_sized(room: Room, fr: dict, rng: np.random.Generator) -> Room:
    """`render`'s room for the scene with the real frame's table and floor (`real_room`):
    its table rectangle; its floor height where the floor is seen (a board on the floor:
    1.5 cm below its top, no legs or furniture; a desk: legs and `render`'s furniture
    around the real table); the room's walls moved out to keep 0.5 m from the table."""
    table = np.asarray(fr["table"], np.float64)
    walls = np.r_[np.minimum(room.room[:2], table[:2] - 0.5),
                  np.maximum(room.room[2:], table[2:] + 0.5)]
    floor_z = room.floor_z if fr["floor_z"] is None else float(fr["floor_z"])
    legs = floor_z < -0.1
    thick = min(room.thick, -0.8 * floor_z)
    furniture = furniture_boxes(table, floor_z, walls, rng) if legs else []
    return dataclasses.replace(room, table=table, floor_z=floor_z, thick=thick, room=walls,
                               furniture=furniture, legs=legs)


def render_frame(ctx, models: dict, fr: dict, seed: int):  # noqa: ANN001, ANN201
    """Our drawing of a real frame: (rgb uint8 as drawn for each camera model, class map).
    The scene as `shade_scene` builds a PR one, in its order: objects, clutter, the room;
    the table's material then tinted to the real table's colour."""
    rng = np.random.default_rng(seed)
    T_world_cam = inv_T(fr["T_cam_world"])
    objs = [models[n] for n in fr["names"]]
    poses = [T_world_cam @ T for T in fr["poses"]]
    from datagen.render.shading import ShadeScene

    room = real_sized(draw_room(ctx.physics.support, rng, True), fr, rng)
    placed = clutter_around(ctx, objs, poses, room, fr, rng)
    shade = ShadeScene()
    for i, (m, T) in enumerate(zip(objs, poses, strict=True)):
        add_object(shade, m, T, [uncast_texture(mat) for mat in pr_materials(m)], i + 1)
    for m, T in placed:
        add_object(shade, m, T, clutter_materials(rng, m, ctx.surfaces))
    boxes = environment_boxes(ctx.physics.support, True, room)
    mats, chosen = env_materials(boxes, True, "table", rng, ctx.surfaces,
                                 {"support": "melamine", "floor": "carpet"})
    tint = {"support": uncast(fr["table_rgb"]), "floor": uncast(fr["floor_rgb"])}
    mats = [tinted(m, tint[b.role]) if tint.get(b.role) is not None else m
            for b, m in zip(boxes, mats, strict=True)]
    add_environment(shade, boxes, mats)
    fr["surfaces"], fr["clutter"] = chosen, [m.name.removeprefix("clutter_") for m, _ in placed]
    target = np.zeros(3)
    lighting = pr_lighting(rng, target)
    h, w = fr["label"].shape
    cam = Camera(fr["K"], w, h)
    drawn = {}
    for model in ("none", "xtion"):  # as `render` draws for each camera model
        light = rgb_sensor.drawn_lighting(lighting, model, target)
        shaded = shade.render(cam, fr["T_cam_world"], light, np.random.default_rng([seed, 1]),
                              2)
        drawn[model] = shaded.rgb
    fr["illuminant"] = rgb_sensor.illuminant_of(lighting)
    classes = (ROOT / "classes.txt").read_text().split()
    lut = np.array([0] + [classes.index(n) + 1 for n in fr["names"]], np.uint8)
    return drawn, lut[shaded.tag.astype(np.int64)]


LUMA = np.array([0.299, 0.587, 0.114])  # BT.601, as the camera's YUV
#: the room exposure (rgb_sensor.SensorState) of each real clip, as rgb_sensor derives
#: `room_exposure_max` from them: 0001 a bright room at base gain, 0000 the dimmest room,
#: at the largest gain. The camera's noise grows with its gain, so each clip is drawn in
#: its own state; clips not named here get a state drawn as `render` draws one.
ROOM_EXPOSURE = {"0001": 1.0, "0000": rgb_sensor.XTION.room_exposure_max}
BLOCK = 16
BINS = ((8, 32), (32, 96), (96, 160), (160, 224))


def _residual(rgb: np.ndarray) -> np.ndarray:
    """Per channel: the image minus its 5 x 5 mean (float)."""
    x = rgb.astype(np.float32)
    return x - cv2.blur(x, (5, 5), borderType=cv2.BORDER_REFLECT)


def flat_blocks(rgb: np.ndarray, label: np.ndarray) -> list[tuple[float, np.ndarray]]:
    """(mean luminance, the block's residual in Y, Cb, Cr) of the 16 x 16 blocks with no
    clipped pixel and a single label (the residual's 2 px border dropped)."""
    res = _residual(rgb)
    ycc = res @ np.array([LUMA, [-0.168736, -0.331264, 0.5], [0.5, -0.418688, -0.081312]],
                         np.float32).T
    lum = rgb.astype(np.float32) @ LUMA.astype(np.float32)
    clipped = rgb.max(-1) >= 254  # white; noise clipped at black is still noise
    out = []
    h, w = label.shape
    for y in range(0, h - BLOCK + 1, BLOCK):
        for x in range(0, w - BLOCK + 1, BLOCK):
            lab = label[y:y + BLOCK, x:x + BLOCK]
            if clipped[y:y + BLOCK, x:x + BLOCK].any() or (lab != lab[0, 0]).any():
                continue
            out.append((float(lum[y:y + BLOCK, x:x + BLOCK].mean()),
                        ycc[y + 2:y + BLOCK - 2, x + 2:x + BLOCK - 2]))
    return out


def frame_noise(blocks: list[tuple[float, np.ndarray]], share: float = 0.2
                ) -> tuple[dict[tuple[int, int], float], list[np.ndarray]]:
    """One frame's noise. Its level: the `share` quantile of all its blocks' Y std (the
    flattest blocks: real surfaces have print, grain, carpet); the blocks within twice that
    level count as flat; per luminance bin with 10+ flat blocks, their median std. Also the
    flat blocks."""
    if not blocks:
        return {}, []
    sd = np.array([b[..., 0].std() for _, b in blocks])
    level = float(np.quantile(sd, share))
    flat = [(m, b, s) for (m, b), s in zip(blocks, sd, strict=True) if s <= 2 * level]
    sigma: dict[tuple[int, int], float] = {}
    for lo, hi in BINS:
        vals = [s for m, _, s in flat if lo <= m < hi]
        if len(vals) >= 10:
            sigma[(lo, hi)] = float(np.median(vals))
    return sigma, [b for _, b, _ in flat]


def noise_stats(frames: list[tuple[str, dict, list[np.ndarray]]]) -> dict:
    """Noise sigma per clip and bin (mean over the clip's frames that have the bin): each
    clip is one room in one camera state, and the noise grows with the camera's gain, so
    the clips are not pooled. Over the chosen blocks of all frames the residual's
    correlation at 1/2/4 px (rows and columns) and its chroma share."""
    out: dict = {}
    for clip in sorted({c for c, _, _ in frames}):
        for lo, hi in BINS:
            vals = [f[(lo, hi)] for c, f, _ in frames if c == clip and (lo, hi) in f]
            out[f"noise sigma {clip}, L {lo}-{hi}"] = float(np.mean(vals)) if vals else np.nan
    chosen = [b for _, _, bs in frames for b in bs]
    for d in (1, 2, 4):
        a = np.concatenate([np.r_[b[:, :-d, 0].ravel(), b[:-d, :, 0].ravel()] for b in chosen])
        c = np.concatenate([np.r_[b[:, d:, 0].ravel(), b[d:, :, 0].ravel()] for b in chosen])
        out[f"noise corr {d} px"] = float(np.corrcoef(a, c)[0, 1])
    var = np.array([[b[..., k].var() for k in range(3)] for b in chosen]).mean(0)
    out["noise chroma share"] = float(var[1:].sum() / var.sum())
    return out


def edge_widths(rgb: np.ndarray, label: np.ndarray, step: int = 3
                ) -> list[tuple[float, float]]:
    """(10-90 % width (px), overshoot) of luminance profiles across object silhouettes
    against the background (label 0), along the normal of the label's edge; the overshoot
    is the profile's largest excess beyond its far level within 4 px past the edge, as a
    share of the step (sharpening's halo)."""
    lum = (rgb.astype(np.float32) @ LUMA.astype(np.float32))
    obj = (label > 0).astype(np.float32)
    sm = cv2.GaussianBlur(obj, (0, 0), 2.0)
    gy, gx = np.gradient(sm)
    inner = (label > 0) & (cv2.erode(obj, np.ones((3, 3), np.uint8)) == 0)
    # only silhouettes against the background: no other object within 8 px outside
    other = np.zeros(label.shape, bool)
    for c in np.unique(label[label > 0]):
        near = cv2.dilate((label == c).astype(np.uint8), np.ones((17, 17), np.uint8)) > 0
        other |= near & (label > 0) & (label != c)
    ys, xs = np.nonzero(inner & ~other)
    ys, xs = ys[::step], xs[::step]
    g = np.hypot(gx[ys, xs], gy[ys, xs])
    ok = g > 1e-3
    ys, xs, g = ys[ok], xs[ok], g[ok]
    if not len(ys):
        return []
    nx, ny = -gx[ys, xs] / g, -gy[ys, xs] / g  # outward
    t = np.arange(-8, 8.01, 0.25, dtype=np.float32)
    px = (xs[:, None] + nx[:, None] * t[None]).astype(np.float32)
    py = (ys[:, None] + ny[:, None] * t[None]).astype(np.float32)
    prof = cv2.remap(lum, px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    widths = []
    for p in prof:
        a, b = p[:8].mean(), p[-8:].mean()  # 8 px inside, 8 px outside (t within 2 px)
        c = b - a
        if abs(c) < 40 or p[:8].std() > 0.1 * abs(c) or p[-8:].std() > 0.1 * abs(c):
            continue
        s = (p - a) / c
        mid = int(np.argmax(np.abs(np.diff(s))[8:-8])) + 8  # the steepest step, |t| < 6
        lo = mid
        while lo > 0 and s[lo] > 0.1:
            lo -= 1
        hi = mid + 1
        while hi < len(s) - 1 and s[hi] < 0.9:
            hi += 1
        if s[lo] > 0.1 or s[hi] < 0.9:
            continue
        t10 = t[lo] + (0.1 - s[lo]) / max(s[lo + 1] - s[lo], 1e-6) * 0.25
        t90 = t[hi - 1] + (0.9 - s[hi - 1]) / max(s[hi] - s[hi - 1], 1e-6) * 0.25
        beyond = s[mid + 1:mid + 17]
        widths.append((float(t90 - t10), float(beyond.max() - 1.0)))
    return widths


def object_colour(rgb: np.ndarray, label: np.ndarray) -> list[tuple[int, float, float]]:
    """(class, median Lab L, median Lab chroma) per object (mask eroded by 3 px)."""
    lab = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2LAB).astype(np.float32)
    out = []
    for c in np.unique(label[label > 0]):
        m = cv2.erode((label == c).astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
        if m.sum() < 200:
            continue
        p = lab[m]
        out.append((int(c), float(np.median(p[:, 0])),
                    float(np.median(np.hypot(p[:, 1] - 128, p[:, 2] - 128)))))
    return out


def image_stats(frames: list[tuple[np.ndarray, np.ndarray]], clips: list[str]) -> dict:
    """The table's statistics over (rgb uint8, class map) frames of `clips` (one each)."""
    noise, widths, colours, clipped, lap, cast, obj_clip = [], [], [], [], [], [], []
    for (rgb, label), clip in zip(frames, clips, strict=True):
        lin = TO_LINEAR[rgb].reshape(-1, 3).mean(0)
        cast.append(lin / lin[1])
        inside = cv2.erode((label > 0).astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
        obj_clip.append(((rgb.max(-1) >= 254)[inside].sum(), inside.sum()))
        noise.append((clip, *frame_noise(flat_blocks(rgb, label))))
        widths += edge_widths(rgb, label)
        colours += object_colour(rgb, label)
        clipped.append(float((rgb.max(-1) >= 254).mean()))
        grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
        lap.append(float(cv2.Laplacian(grey, cv2.CV_64F)[label == 0].var()))
    out = noise_stats(noise)
    out["edge width 10-90 % (px)"] = float(np.median([w for w, _ in widths]))
    out["edge overshoot"] = float(np.median([o for _, o in widths]))
    by_class: dict[int, list] = {}
    for c, L, ch in colours:
        by_class.setdefault(c, []).append((L, ch))
    out["object lightness (Lab L)"] = float(np.mean([np.mean([v[0] for v in vs])
                                                     for vs in by_class.values()]))
    out["object saturation (Lab chroma)"] = float(np.mean([np.mean([v[1] for v in vs])
                                                          for vs in by_class.values()]))
    out["clipped share"] = float(np.mean(clipped))
    out["clipped share, objects"] = float(sum(c for c, _ in obj_clip) /
                                          max(sum(n for _, n in obj_clip), 1))
    out["grey world R/G (linear)"] = float(np.mean([c[0] for c in cast]))
    out["grey world B/G (linear)"] = float(np.mean([c[2] for c in cast]))
    out["background Laplacian variance"] = float(np.mean(lap))
    out["_per_class"] = {c: np.mean(vs, 0).tolist() for c, vs in by_class.items()}
    return out


COLUMNS = ("real", "none", "xtion")


def models_and_skipped(bake_frames: str | None) -> tuple[Path, frozenset[int]]:
    """The models to draw (the real ones, or with `bake_frames` textures baked from those
    frames of each clip: the sim-to-real bench's cached `datagen bake-textures`) and the
    frame numbers not to measure (those baked from). Bad input: one line, exit code 2."""
    if not bake_frames:
        return ROOT / "models", frozenset()
    from s2r import data

    try:
        skip = data.frame_numbers(bake_frames, "--bake-frames")
        left = [p for p in (ROOT / "data").glob("*/*-meta.mat")
                if int(p.name.removesuffix("-meta.mat")) not in skip]
        if not left:
            raise data.BenchError(f"--bake-frames {bake_frames} leaves no frame to measure")
        return data.baked_models(ROOT, ROOT / "models", bake_frames), skip
    except data.BenchError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


def through_xtion(drawn: np.ndarray, fr: dict, seed: int, k: int) -> tuple[np.ndarray, dict]:
    """Frame k's drawing through `xtion` as `render` applies it: the scene's camera state
    (room exposure, white balance error) from its own stream, the noise from another; the
    room exposure the clip's own (`ROOM_EXPOSURE`: its room's light)."""
    state = rgb_sensor.draw_state(np.random.default_rng([seed, k, 0]))
    clip = fr["name"].split("/")[0]
    if clip in ROOM_EXPOSURE:
        state = dataclasses.replace(state, room_exposure=ROOM_EXPOSURE[clip])
    return rgb_sensor.apply(drawn, "xtion", np.random.default_rng([seed, k, 1]), fr["K"],
                            fr["illuminant"], state)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=10, help="per clip (of 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--verbose", action="store_true", help="what the sensor set per frame")
    ap.add_argument("--figure", type=Path, help="also write real | none | xtion of frames")
    ap.add_argument("--bake-frames", help="bake the objects' textures from these frames of "
                    "each clip (datagen bake-textures, as bench/sim2real.py does), draw with "
                    "them and measure the other frames only, e.g. 1-10")
    args = ap.parse_args()
    if args.figure is not None and args.figure.resolve().is_relative_to(ROOT.resolve()):
        print(f"error: --figure {args.figure}: inside the real data {ROOT}", file=sys.stderr)
        sys.exit(2)
    if not ROOT.is_dir() or args.frames < 1:
        print(f"error: real data not found at {ROOT}" if args.frames >= 1 else
              "error: --frames must be at least 1", file=sys.stderr)
        sys.exit(2)
    classes = (ROOT / "classes.txt").read_text().split()
    models, skip = models_and_skipped(args.bake_frames)
    cfg = RenderConfig(preset="pr", objects=classes, models=[str(models)],
                       camera_model="ycbv")
    with tempfile.TemporaryDirectory() as tmp:
        ctx = setup({"render": cfg.model_dump(mode="json"), "mask_format": "rle"}, Path(tmp))
        images: dict[str, list] = {c: [] for c in COLUMNS}
        names = []
        for k, fr in enumerate(real_frames(args.frames, skip)):
            names.append(fr["name"])
            drawn, cls = render_frame(ctx, ctx.models, fr, args.seed * 1000 + k)
            images["real"].append((fr["rgb"], fr["label"]))
            images["none"].append((drawn["none"], cls))
            out, info = through_xtion(drawn["xtion"], fr, args.seed, k)
            images["xtion"].append((out, cls))
            if args.verbose:
                print(fr["name"], fr["surfaces"], fr["clutter"], info)
        ctx.close()
    clips = [n.split("/")[0] for n in names]
    cols = {c: image_stats(images[c], clips) for c in COLUMNS}
    print(f"{len(images['real'])} real frames; the objects at their GT poses"
          + (f", textures baked from frames {args.bake_frames}" if args.bake_frames else ""))
    print(f"{'':34s}" + "".join(f"{c:>10s}" for c in COLUMNS) + "   (ours / real)")
    for key in [k for k, v in cols["real"].items() if not k.startswith("_")
                and np.isfinite(v)]:  # noise bins a real clip has no flat blocks in: left out
        real = cols["real"][key]
        ratio = " ".join(f"{cols[n][key] / real:5.2f}" if real else "  n/a" for n in COLUMNS[1:])
        print(f"{key:34s}" + "".join(f"{cols[c][key]:10.3f}" for c in COLUMNS) + f"   {ratio}")
    if args.figure:
        figure(args.figure, images)


def figure(path: Path, images: dict) -> None:
    rows = []
    n = len(images["real"])
    for k in (0, n - 1):
        tiles = []
        for c in COLUMNS:
            img = np.ascontiguousarray(images[c][k][0][..., ::-1])
            cv2.putText(img, {"real": "real Xtion"}.get(c, f"--rgb-sensor {c}"), (10, 30),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.9, (255, 255, 255), 2)
            tiles.append(img)
        rows.append(np.hstack(tiles))
    cv2.imwrite(str(path), cv2.resize(np.vstack(rows), None, fx=0.5, fy=0.5,
                                      interpolation=cv2.INTER_AREA))


if __name__ == "__main__":
    main()
