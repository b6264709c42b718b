"""Soft shadows of the ray-cast shading (issue 38 item 3): noise left in penumbrae, glossy
speckle, time, and the shadow ring ratio of a PR render.

One PR-like view (640 x 480): an untextured laminate-coloured table (texture would dominate
the residual), a box, a lying handle (a smooth cylinder),
a standing glossy can and a mug-sized cylinder, lit by a 25 cm key light and a 10 cm fill
from above with a room's ambient light (datagen.scene.lights.pr_lighting's ranges).

- penumbra pixels: hits (not on a surface edge) where some light's visibility, measured by
  this script with 64 rays to points of the light's disc (its own ray caster, so any drawer
  can be judged), lies in [0.05, 0.95];
- residual noise: luminance (0.2126 R + 0.7152 G + 0.0722 B of the 8-bit image) minus its
  5 x 5 surface-aware mean (same tag, depth within 2 %, normals within 25
  degrees, anti-aliased edge pixels left out), RMS over the penumbra pixels,
  grey levels; "floor": the same on the image without shadows (what the texture alone
  leaves) -- no sensor noise is applied here;
- speckle: glossy-can pixels brighter than their 3 x 3 same-surface median by > 25 levels;
- time: median wall and CPU seconds of ShadeScene.render (3 runs, supersample 2; CPU time
  is the number to compare on a shared machine);
- ring ratio: bench/realism.py's shadow ring ratio over `datagen render --preset pr`
  (`--scenes` x `--views`, seed 0), < 0.9 means visible contact shadows.

    PYTHONPATH=. .venv/bin/python bench/shadows.py [--scenes 2] [--views 2] [--no-ring]

Before/after: the same command with PYTHONPATH set to a checkout of the older code (the
script uses only ShadeScene's public calls). Cycles (same view, `--samples`): where bpy is
importable; otherwise says so.
"""

from __future__ import annotations

import argparse
import importlib.util
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

from datagen.geometry.camera import Camera
from datagen.geometry.se3 import make_T
from datagen.render.materials import solid
from datagen.render.shading import AreaLight, Lighting, ShadeScene, box_mesh, kelvin_rgb

W, H = 640, 480
CAM = Camera.from_fxfy(540, 540, 319.5, 239.5, W, H)
LUMA = np.array([0.2126, 0.7152, 0.0722])


def _look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """T_cam_world (OpenCV camera) at `eye` looking at `target`, world z up."""
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R_wc = np.stack([x, y, z], 1)
    return make_T(R_wc.T, -R_wc.T @ eye)


def scene(cls: type = ShadeScene) -> tuple[ShadeScene, list, Lighting, np.ndarray, int]:
    """(scene, its meshes (vertices world, faces), lighting, T_cam_world, the can's tag)."""
    sc = cls(0)
    meshes = []

    def add(v: np.ndarray, f: np.ndarray, T: np.ndarray, mat, tag: int,  # noqa: ANN001
            vn: np.ndarray | None = None) -> None:
        sc.add(v, f, T, mat, vertex_normals=vn, tag=tag)
        meshes.append((np.asarray(v) @ T[:3, :3].T + T[:3, 3], np.asarray(f)))

    v, f = box_mesh((0.6, 0.45, 0.01))
    add(v, f, make_T(np.eye(3), np.array([0, 0, -0.01])),
        solid((0.72, 0.62, 0.5), 0.45, 0.08), 1)  # untextured: the residual is noise
    v, f = box_mesh((0.08, 0.05, 0.11))
    add(v, f, make_T(np.eye(3), np.array([-0.12, 0.05, 0.11])), solid((0.75, 0.3, 0.2)), 2)
    handle = trimesh.creation.cylinder(0.015, 0.3, sections=48)
    R = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0])[:3, :3]
    add(handle.vertices, handle.faces, make_T(R, np.array([0.05, -0.12, 0.015])),
        solid((0.9, 0.55, 0.2), 0.5, 0.05), 3, handle.vertex_normals)
    can = trimesh.creation.cylinder(0.033, 0.1, sections=64)
    add(can.vertices, can.faces, make_T(np.eye(3), np.array([0.12, 0.08, 0.05])),
        solid((0.7, 0.7, 0.72), 0.15, 0.6), 4, can.vertex_normals)
    mug = trimesh.creation.cylinder(0.04, 0.09, sections=64)
    add(mug.vertices, mug.faces, make_T(np.eye(3), np.array([0.0, 0.16, 0.045])),
        solid((0.2, 0.35, 0.7)), 5, mug.vertex_normals)
    lights = (AreaLight((0.5, -0.4, 1.3), 0.25, kelvin_rgb(4200), 1.1, 1.5),
              AreaLight((-0.6, 0.3, 1.6), 0.1, kelvin_rgb(5600), 0.4, 1.5))
    amb = np.asarray(kelvin_rgb(6500)) * 0.2
    lighting = Lighting(lights, (float(amb[0]), float(amb[1]), float(amb[2])))
    T_cw = _look_at(np.array([0.05, -0.7, 0.55]), np.array([0.0, 0.03, 0.03]))
    return sc, meshes, lighting, T_cw, 4


def _points(depth: np.ndarray, T_cw: np.ndarray) -> np.ndarray:
    """(H * W, 3) world points of the pixel centres at z-depth `depth`."""
    v, u = np.divmod(np.arange(W * H), W)
    xc = np.stack([(u - CAM.K[0, 2]) / CAM.K[0, 0], (v - CAM.K[1, 2]) / CAM.K[1, 1],
                   np.ones(W * H)], 1) * depth.reshape(-1, 1)
    R_wc = T_cw[:3, :3].T
    return xc @ R_wc.T + (-R_wc @ T_cw[:3, 3])


def _caster(meshes: list):  # noqa: ANN202 - an open3d RaycastingScene of the meshes
    import open3d as o3d

    rc = o3d.t.geometry.RaycastingScene()
    for v, f in meshes:
        rc.add_triangles(o3d.core.Tensor(v.astype(np.float32)),
                         o3d.core.Tensor(f.astype(np.uint32)))
    return rc


def normals(meshes: list, T_cw: np.ndarray) -> np.ndarray:
    """(H, W, 3) geometric normals (world) of what the pixel centres see."""
    import open3d as o3d

    v, u = np.divmod(np.arange(W * H), W)
    d = np.stack([(u - CAM.K[0, 2]) / CAM.K[0, 0], (v - CAM.K[1, 2]) / CAM.K[1, 1],
                  np.ones(W * H)], 1) @ T_cw[:3, :3]
    eye = -T_cw[:3, :3].T @ T_cw[:3, 3]
    rays = np.concatenate([np.broadcast_to(eye, d.shape), d], 1).astype(np.float32)
    ans = _caster(meshes).cast_rays(o3d.core.Tensor(rays))
    n = ans["primitive_normals"].numpy()
    n = np.where((np.einsum("ij,ij->i", n, d) > 0)[:, None], -n, n)
    return n.reshape(H, W, 3)


def visibility(meshes: list, lighting: Lighting, depth: np.ndarray, T_cw: np.ndarray,
               rays: int = 64) -> np.ndarray:
    """(L, H, W) share of `rays` rays from each pixel's surface point to points spread over
    each light's disc (facing the point) that reach it."""
    import open3d as o3d

    rc = _caster(meshes)
    p = _points(depth, T_cw)
    eye = -T_cw[:3, :3].T @ T_cw[:3, 3]
    view = eye - p
    p = p + view / np.maximum(np.linalg.norm(view, axis=1, keepdims=True), 1e-9) * 5e-4
    k = np.arange(rays) + 0.5
    r, phi = np.sqrt(k / rays), k * np.pi * (3 - np.sqrt(5))  # a Vogel spiral
    out = []
    for li in lighting.lights:
        c = np.asarray(li.position)
        a = (c - p.mean(0)) / np.linalg.norm(c - p.mean(0))
        e1 = np.cross(a, [1.0, 0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(a, e1)
        q = c + li.radius * (r[:, None] * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2))
        seen = np.zeros(len(p))
        for qq in q:
            d = qq - p
            rr = np.concatenate([p, d], 1).astype(np.float32)
            seen += ~rc.test_occlusions(o3d.core.Tensor(rr), tnear=0.0, tfar=0.9999
                                        ).numpy().astype(bool)
        out.append((seen / rays).reshape(H, W))
    return np.stack(out)


def _same(surf: tuple[np.ndarray, np.ndarray, np.ndarray], dy: int, dx: int
          ) -> tuple[tuple[slice, slice], np.ndarray]:
    """(the neighbour's slice of a 2-padded image, whether it lies on the same surface: same
    tag, depth within 2 %, normals within 25 degrees) for the offset (dy, dx)."""
    tag, depth, nrm = surf
    pad = 2
    sl = (slice(pad + dy, pad + dy + H), slice(pad + dx, pad + dx + W))
    tp = np.pad(tag, pad, mode="edge")[sl]
    dp = np.pad(depth, pad, mode="edge")[sl]
    npd = np.pad(nrm, ((pad, pad), (pad, pad), (0, 0)), mode="edge")[sl]
    same = (tp == tag) & (np.abs(dp - depth) <= 0.02 * depth) & \
        (np.einsum("ijk,ijk->ij", npd, nrm) > 0.9)
    return sl, same


def surface_mean(lum: np.ndarray, surf: tuple, r: int) -> np.ndarray:
    """Mean of `lum` over the (2r + 1)^2 neighbourhood on the same surface, edge pixels
    (anti-aliased blends of two surfaces) left out."""
    lp = np.pad(lum, 2, mode="edge")
    ok = np.pad(~edges(surf), 2, mode="edge")
    acc, cnt = np.zeros_like(lum), np.zeros_like(lum)
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            sl, same = _same(surf, dy, dx)
            same &= ok[sl]
            acc += np.where(same, lp[sl], 0)
            cnt += same
    return acc / np.maximum(cnt, 1)


def surface_median3(lum: np.ndarray, surf: tuple) -> np.ndarray:
    lp = np.pad(lum, 2, mode="edge")
    stack = []
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            sl, same = _same(surf, dy, dx)
            stack.append(np.where(same, lp[sl], np.nan))
    return np.nanmedian(np.stack(stack), 0)


def edges(surf: tuple) -> np.ndarray:
    """Pixels with a 4-neighbour on another surface."""
    e = np.zeros(surf[0].shape, bool)
    for dy, dx in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        e |= ~_same(surf, dy, dx)[1]
    return e


def sharp(vis: np.ndarray) -> np.ndarray:
    """(H, W) pixels where some light's visibility changes by more than 0.3 within the 5 x 5
    neighbourhood: contact shadows a few pixels wide, true edges rather than penumbrae."""
    import cv2

    k = np.ones((5, 5), np.uint8)
    return np.stack([cv2.dilate(v.astype(np.float32), k) - cv2.erode(v.astype(np.float32), k)
                     for v in vis]).max(0) > 0.3


def lum_of(rgb: np.ndarray) -> np.ndarray:
    return rgb.astype(np.float64) @ LUMA


def measure(rgb: np.ndarray, surf: tuple, pen: np.ndarray, can: int) -> tuple[float, int]:
    """(RMS residual in the penumbra pixels, speckle pixels on the can)."""
    lum = lum_of(rgb)
    res = lum - surface_mean(lum, surf, 2)
    glossy = (surf[0] == can) & ~edges(surf)
    speck = int(((lum - surface_median3(lum, surf)) > 25)[glossy].sum())
    return float(np.sqrt(np.mean(res[pen] ** 2))), speck


def ring_ratio(scenes: int, views: int) -> float:
    from datagen.jobs.render import run_render
    from datagen.scene.config import RenderConfig

    spec = importlib.util.spec_from_file_location("realism", Path(__file__).with_name(
        "realism.py"))
    assert spec is not None and spec.loader is not None
    realism = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(realism)
    out = Path(tempfile.mkdtemp()) / "pr"
    run_render(RenderConfig(scenes=scenes, views=views, preset="pr"), out, seed=0)
    return float(realism.shadow_ring(out))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=2)
    ap.add_argument("--views", type=int, default=2)
    ap.add_argument("--no-ring", action="store_true")
    ap.add_argument("--samples", type=int, default=64, help="Cycles: paths per pixel")
    ap.add_argument("--save", type=Path, help="write the view's PNG here")
    args = ap.parse_args()
    sc, meshes, lighting, T_cw, can = scene()
    times, cpu, shaded = [], [], None
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        shaded = sc.render(CAM, T_cw, lighting, np.random.default_rng(0), 2)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    assert shaded is not None
    depth = shaded.depth.astype(np.float64)
    surf = (shaded.tag.astype(np.int64), depth, normals(meshes, T_cw))
    vis = visibility(meshes, lighting, depth, T_cw)
    pen = ((vis > 0.05) & (vis < 0.95)).any(0) & (depth > 0) & ~edges(surf) & ~sharp(vis)
    noshadow = sc.render(CAM, T_cw, Lighting(lighting.lights, lighting.ambient,
                                             shadows=False), np.random.default_rng(0), 2)
    ours, speck = measure(shaded.rgb, surf, pen, can)
    floor, speck0 = measure(noshadow.rgb, surf, pen, can)
    print(f"penumbra pixels: {int(pen.sum())} of {int((depth > 0).sum())} hits")
    print(f"ours:   residual noise {ours:.2f} grey levels (floor without shadows "
          f"{floor:.2f}), glossy speckle {speck} px (without shadows {speck0}), "
          f"{np.median(times):.2f} s/render ({np.median(cpu):.2f} s CPU)")
    if args.save:
        import cv2

        cv2.imwrite(str(args.save), shaded.rgb[..., ::-1])
    try:
        from datagen.render import cycles

        cycles.require_bpy()
    except Exception as e:  # noqa: BLE001 - bpy missing is the usual case
        print(f"cycles: not measured ({str(e).splitlines()[0]})")
    else:
        from datagen.render.recorded import RecordedScene

        csc, _, _, _, _ = scene(RecordedScene)
        rend = cycles.CyclesRenderer(cycles.CyclesSettings(samples=args.samples))
        img = rend.render(csc, CAM, T_cw, lighting, 0, None).rgb
        res, sp = measure(img, surf, pen, can)
        print(f"cycles: residual noise {res:.2f} grey levels ({args.samples} samples), "
              f"glossy speckle {sp} px; ours / cycles {ours / max(res, 1e-9):.2f}")
    if not args.no_ring:
        print(f"shadow ring ratio (PR render {args.scenes} x {args.views}, seed 0): "
              f"{ring_ratio(args.scenes, args.views):.3f}")


if __name__ == "__main__":
    main()
