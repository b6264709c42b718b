"""Benchmark `datagen render`: images/s for PR and DR at 640x480 and 1280x720 with 5 objects
per scene, 1 and 2 workers, next to the bare image rate (ray-cast colour, labels and depth)
of the same scenes; and resident memory over a long run.

    .venv/bin/python bench/render.py [--scenes 6] [--views 5] [--rss-images 1000]
        [--lights 2]
    .venv/bin/python bench/render.py --renderers [--samples 16,32,64] [--figure PNG]

`--renderers`: seconds per 640x480 image of one view of a 5-object PR scene (its room,
furniture and clutter) for each colour renderer: the ray-cast shading (`raycast`, the
default), pybullet EGL and TinyRenderer (the 5 objects alone: pybullet draws no room; EGL
prints "unavailable" where its plugin does not load) and Cycles (`--renderer cycles`:
OpenImageDenoise, 4 bounces, adaptive threshold 0.05, the defaults) at each `--samples`,
and at 32 samples with every pixel taking every sample; wall time and the process's
CPU time / 2 (what a render that keeps both cores busy takes on 2 idle cores when other
work shares the machine), with the load average. Cycles' first view of a scene (scene
upload, BVH, textures) is timed apart. `--figure`: a wider view of the same scene from
raycast and Cycles side by side (docs/usage.md).

End-to-end includes physics, labels, amodal masks, PNG encoding and writing. The bare rate
renders the same scene's views (same bodies, environment, lights) with nothing else; it is
measured just before and just after each 1-worker run and the two are averaged, because this
machine's speed drifts. "2 bare processes" renders in two processes side by side: the most
that 2 workers could gain over the bare rate if labelling and writing were free. With P that
gain, R the bare time per image and s the 1-worker share of bare: side by side a render
takes 2R/P of the machine's 2 cores, and the rest of a view R(1 - s)/s of one core; even if
that rest scaled perfectly, 2 workers stay below 2 / (2 s / P + 1 - s) times 1 worker
(printed as the bound).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from _rss import RssSampler

from datagen.geometry.se3 import inv_T
from datagen.jobs.render import run_render
from datagen.run.runner import share_cores
from datagen.scene.cameras import sample_camera
from datagen.scene.config import RenderConfig
from datagen.scene.environments import draw_room
from datagen.scene.lights import dr_lighting, pr_lighting
from datagen.scene.world import setup, shade_scene


def bare_rate(cfg: RenderConfig, frames: int, ready: Any = None) -> float:
    """The images of one scene's views alone (built with the job's own code: the ray-cast
    colour image, labels and depth), without labelling chains or writing. `ready`: a
    barrier to wait at before timing (processes measured side by side)."""
    ctx = setup({"render": cfg.model_dump(mode="json"), "mask_format": "rle"},
                Path(tempfile.mkdtemp()))
    rng = np.random.default_rng(0)
    pr = cfg.preset == "pr"
    models = [ctx.models[cfg.objects[k % len(cfg.objects)]] for k in range(5)]
    dist = [] if pr else ctx.distractors[:2]
    room = draw_room(ctx.physics.support, rng, cfg.furniture)
    drop = ctx.physics.drop(models + dist, rng, table=room.table if cfg.furniture else None)
    shade, _ = shade_scene(ctx, rng, pr, models, dist, drop.poses, room)
    cam = cfg.camera_intrinsics()
    target = np.mean([T[:3, 3] for T in drop.poses[:5]], axis=0)
    views = [inv_T(sample_camera(cfg.camera, target, rng)[0]) for _ in range(8)]
    lighting = pr_lighting(rng, target) if pr else dr_lighting(rng, target, cfg.dr_lights)
    if ready is not None:
        ready.wait()
    t = time.perf_counter()
    for i in range(frames):
        shade.render(cam, views[i % len(views)], lighting, rng, cfg.supersample)
    rate = frames / (time.perf_counter() - t)
    ctx.physics.close()
    return rate


def _bare_in_process(cfg_json: dict, frames: int, ready: Any, results: Any) -> None:
    share_cores(2)  # as a pool worker of a 2-worker run
    results.put(bare_rate(RenderConfig.model_validate(cfg_json), frames, ready))


def bare_pair(cfg: RenderConfig, frames: int) -> float:
    """Bare images/s of two processes rendering side by side (summed): the most that two
    workers can reach on this machine, with nothing but the render to do."""
    ctx = mp.get_context("spawn")
    ready, results = ctx.Barrier(2), ctx.Queue()
    procs = [ctx.Process(target=_bare_in_process,
                         args=(cfg.model_dump(mode="json"), frames, ready, results))
             for _ in range(2)]
    for pr in procs:
        pr.start()
    rates = [results.get() for _ in procs]
    for pr in procs:
        pr.join()
    return sum(rates)


def _timed(fn: Any, repeats: int = 1) -> tuple[float, float, Any]:
    """(wall s, CPU s / 2, last result) per call, the mean of `repeats` calls."""
    wall = cpu = 0.0
    out = None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        wall += time.perf_counter() - t
        cpu += time.process_time() - c
    return wall / repeats, cpu / 2 / repeats, out


def renderers(samples: list[int], figure: Path | None) -> None:
    """Seconds per 640x480 image of one PR view for each colour renderer (module doc)."""
    from datagen.render import cycles
    from datagen.render.lighting import Light
    from datagen.render.pybullet_backend import Renderer

    cfg = RenderConfig(preset="pr", objects_per_scene=(5, 5), renderer="cycles")
    ctx = setup({"render": cfg.model_dump(mode="json"), "mask_format": "rle"},
                Path(tempfile.mkdtemp()))
    rng = np.random.default_rng(0)
    models = [ctx.models[cfg.objects[k % len(cfg.objects)]] for k in range(5)]
    room = draw_room(ctx.physics.support, rng, cfg.furniture)
    drop = ctx.physics.drop(models, rng, table=room.table)
    shade, _ = shade_scene(ctx, rng, True, models, [], drop.poses, room)
    cam = cfg.camera_intrinsics()
    target = np.mean([T[:3, 3] for T in drop.poses[:5]], axis=0)
    T_cw = inv_T(sample_camera(cfg.camera, target, rng, shade, cam, cfg.object_share)[0])
    lighting = pr_lighting(rng, target)
    ctx.close()  # its Blender session too: each row below makes its own
    load = os.getloadavg()
    print(f"one 640x480 PR view, 5 shipped tools, {len(shade.surfaces)} surfaces (room, "
          f"furniture, clutter), {os.cpu_count()} CPUs, load average {load[0]:.2f} "
          f"{load[1]:.2f} {load[2]:.2f}; s per image: wall | CPU / 2")
    w, c, _ = _timed(lambda: shade.render(cam, T_cw, lighting, rng, cfg.supersample), 3)
    print(f"raycast (supersample {cfg.supersample}, shadows): {w:6.2f} | {c:6.2f}")
    T_cam_objs = [T_cw @ T for T in drop.poses[:5]]
    for backend in ("egl", "tiny"):
        try:
            r = Renderer(backend=backend)  # type: ignore[arg-type]
        except RuntimeError:
            print(f"pybullet {backend}: unavailable (its plugin does not load here)")
            continue
        r.render_instances(cam, models, T_cam_objs, Light())  # bodies made, first draw
        w, c, _ = _timed(lambda r=r: r.render_instances(cam, models, T_cam_objs, Light()), 3)
        print(f"pybullet {backend} (the objects alone): {w:6.2f} | {c:6.2f}")
        r.close()
    # and the target's setting with every pixel taking every sample
    runs = [(n, 0.05) for n in samples] + [(32 if 32 in samples else max(samples), 0.0)]
    for n, threshold in runs:
        rend = cycles.CyclesRenderer(cycles.CyclesSettings(samples=n,
                                                           adaptive_threshold=threshold))
        w0, c0, _ = _timed(lambda rend=rend: rend.render(shade, cam, T_cw, lighting, 1))
        w, c, _ = _timed(lambda rend=rend: rend.render(shade, cam, T_cw, lighting, 2))
        how = f"adaptive {threshold}" if threshold else "every pixel every sample"
        print(f"cycles {n:3d} samples ({how}) + OpenImageDenoise: {w:6.2f} | {c:6.2f} "
              f"(first view of the scene {w0:.2f} | {c0:.2f}; load {os.getloadavg()[0]:.2f})")
        rend.close()
    if figure is not None:  # a wider view of the same scene: the room shows
        import cv2

        T_fig = inv_T(sample_camera(cfg.camera, target, np.random.default_rng(3), shade, cam,
                                    (0.04, 0.06))[0])
        rend = cycles.CyclesRenderer(cycles.CyclesSettings())
        traced = rend.render(shade, cam, T_fig, lighting, 1)
        rend.close()
        tiles = []
        for img, name in ((shade.render(cam, T_fig, lighting, rng, cfg.supersample).rgb,
                           "raycast (default)"),
                          (traced.rgb, "cycles, 32 samples + denoiser")):
            t = cv2.resize(img[..., ::-1], (400, 300), interpolation=cv2.INTER_AREA)
            (tw, th), _ = cv2.getTextSize(name, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
            cv2.rectangle(t, (0, 0), (tw + 12, th + 12), (30, 30, 30), -1)
            cv2.putText(t, name, (6, th + 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                        cv2.LINE_AA)
            tiles.append(t)
        cv2.imwrite(str(figure), np.concatenate(tiles, 1), [cv2.IMWRITE_PNG_COMPRESSION, 9])
        print(f"wrote {figure}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--renderers", action="store_true",
                    help="only seconds per image of each colour renderer (module doc)")
    ap.add_argument("--samples", default="16,32,64", help="--renderers: Cycles samples")
    ap.add_argument("--figure", type=Path, help="--renderers: write raycast | Cycles here")
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--views", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3,
                    help="bare, 1-worker and 2-worker runs alternate this many times; "
                         "medians are printed (this machine's speed drifts by 10-20 %%)")
    ap.add_argument("--rss-images", type=int, default=1000)
    ap.add_argument("--lights", type=int, default=2, help="DR lights per view")
    args = ap.parse_args()
    if args.renderers:
        renderers([int(x) for x in args.samples.split(",")], args.figure)
        return
    tmp = Path(tempfile.mkdtemp(prefix="bench-render-"))
    base = dict(objects_per_scene=(5, 5), distractors_per_scene=(2, 2), views=args.views,
                dr_lights=args.lights)
    print(f"5 shipped tools per scene, {args.views} views per scene, "
          f"{os.cpu_count()} CPUs; images/s after start-up (steady), median of "
          f"{args.rounds} alternating rounds")
    try:
        for w, h in ((640, 480), (1280, 720)):
            for preset in ("pr", "dr"):
                cfg = RenderConfig(**base, preset=preset, width=w, height=h,  # type: ignore
                                   scenes=args.scenes)
                rows = []
                for _ in range(args.rounds):
                    before = bare_rate(cfg, 3 * args.views)
                    rates = []
                    for workers in (1, 2):
                        out = tmp / f"{preset}{w}-{workers}"
                        man = run_render(cfg, out, seed=0, workers=workers)
                        if workers == 1:
                            bare = (before + bare_rate(cfg, 3 * args.views)) / 2
                        steady = man["run"].get("steady_items_per_s")
                        if steady is None:
                            raise SystemExit(f"{workers} workers: too few scenes for a rate "
                                             "after start-up; raise --scenes")
                        rates.append(steady * args.views)
                        shutil.rmtree(out)
                    pair = bare_pair(cfg, 3 * args.views)
                    rows.append((bare, rates[0], rates[1], rates[0] / bare, rates[1] / rates[0],
                                 pair / bare))
                b, r1, r2, share, scale, pair = np.median(np.array(rows), axis=0)
                spread = ", ".join(f"{r[3]:.2f}" for r in rows)
                scales = ", ".join(f"{r[4]:.2f}" for r in rows)
                print(f"{w}x{h} {preset}: bare {b:5.1f}/s | 1 worker {r1:5.1f}/s "
                      f"({share:.2f} of bare; rounds {spread}) | 2 workers {r2:5.1f}/s "
                      f"({scale:.2f}x; rounds {scales}) | 2 bare processes {pair:.2f}x bare, "
                      f"so 2 workers <= {2 / (2 * share / pair + 1 - share):.2f}x")
        if args.rss_images:
            scenes = max(1, args.rss_images // args.views)
            cfg = RenderConfig(**base, preset="mix", scenes=scenes)  # type: ignore[arg-type]
            with RssSampler() as rss:
                man = run_render(cfg, tmp / "rss", seed=0, workers=1)
            print(f"memory, {scenes * args.views} images (640x480 mix), 1 worker "
                  f"({man['run']['steady_items_per_s'] * args.views:.1f} images/s): "
                  f"{rss.report()}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
