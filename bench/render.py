"""Benchmark `datagen render`: images/s for PR and DR at 640x480 and 1280x720 with 5 objects
per scene, 1 and 2 workers, next to the bare image rate (ray-cast colour, labels and depth)
of the same scenes; and resident memory over a long run.

    .venv/bin/python bench/render.py [--scenes 6] [--views 5] [--rss-images 1000]
        [--lights 2]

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
from datagen.jobs.render import run_render, setup, shade_scene
from datagen.run.runner import share_cores
from datagen.scene.cameras import sample_camera
from datagen.scene.config import RenderConfig
from datagen.scene.environments import draw_room
from datagen.scene.lights import dr_lighting, pr_lighting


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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--views", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3,
                    help="bare, 1-worker and 2-worker runs alternate this many times; "
                         "medians are printed (this machine's speed drifts by 10-20 %%)")
    ap.add_argument("--rss-images", type=int, default=1000)
    ap.add_argument("--lights", type=int, default=2, help="DR lights per view")
    args = ap.parse_args()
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
