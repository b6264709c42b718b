"""Benchmark `datagen render`: images/s for PR and DR at 640x480 and 1280x720 with 5 objects
per scene, 1 and 2 workers, next to the bare image rate (ray-cast colour, labels and depth)
of the same scenes; and resident memory over a long run.

    .venv/bin/python bench/render.py [--scenes 6] [--views 5] [--rss-images 1000]
        [--lights 2]
    .venv/bin/python bench/render.py --renderers [--sizes 640x480,1280x720]
        [--samples 4,16] [--e2e-scenes 4] [--rounds 3] [--no-e2e | --e2e-only]
        [--e2e-renderers raycast,pybullet,cycles] [--figure PNG]

`--renderers`: first the drawing alone, seconds per image of one view of a 5-object scene
(PR: its room, furniture and clutter; DR: 2 distractors, clutter and a background), at each
`--sizes`, for each colour drawer: the ray-cast shading (`raycast`, the default; its labels'
rays timed apart), pybullet EGL and TinyRenderer (every surface of the recorded scene; the
scene's first view, which builds its bodies, timed apart) at supersample 1 and 2, and
Cycles at each `--samples` where bpy imports (run it in .venv-cycles). Then end to end
(`run_render`, 1 worker, `--e2e-scenes` scenes, the first one start-up), raycast and
pybullet (auto backend) at supersample 1 and 2 interleaved `--rounds` times, medians, with
pybullet's speed-up against the issue's targets (DR 5x, PR 3x), and Cycles (its defaults)
where bpy imports; under each end-to-end row its CPU per image split by stage (`Stages`:
physics, label rays, drawing, building pybullet's bodies, the camera model, writing, ...).
Wall time and CPU time / 2 (the process's and its pybullet drawing process's: what a render
that keeps both cores busy takes on 2 idle cores when other work shares the machine), with
the load average; every process runs with a 2-worker run's threads (`share_cores(2)`).
`--figure`: PR and DR views from raycast, pybullet EGL, TinyRenderer (and Cycles where bpy
imports) side by side (docs/images/render_three.png).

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
from datagen.scene import textures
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


def _load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def _scene(style: str, width: int, height: int, seed: int = 0) -> Any:
    """One 5-tool scene of `style` with 4 pieces of clutter (PR: its room and furniture;
    DR: 2 distractors and a background per view) as the job builds it, 5 camera views and
    their lights."""
    cfg = RenderConfig(preset=style, objects_per_scene=(5, 5), width=width,  # type: ignore
                       height=height, renderer="pybullet")
    ctx = setup({"render": cfg.model_dump(mode="json"), "mask_format": "rle"},
                Path(tempfile.mkdtemp()))
    assert ctx.drawer is not None
    ctx.drawer.close()  # only the recorded scene is wanted; each row makes its drawer
    rng = np.random.default_rng(seed)
    pr = style == "pr"
    models = [ctx.models[cfg.objects[k % len(cfg.objects)]] for k in range(5)]
    dist = [] if pr else ctx.distractors[:2]
    room = draw_room(ctx.physics.support, rng, cfg.furniture)
    kinds = {m.name: m for m in ctx.clutter}
    pieces = [kinds[f"clutter_{cfg.clutter_kinds[k]}"] for k in (0, 2, 5, 7)]
    drop = ctx.physics.drop(models + dist, rng, settle=5, clutter=pieces,
                            table=room.table if cfg.furniture else None)
    placed = list(zip([pieces[k] for k in drop.kept], drop.clutter, strict=True))
    shade, _ = shade_scene(ctx, rng, pr, models, dist, drop.poses, room, placed)
    cam = cfg.camera_intrinsics()
    target = np.mean([T[:3, 3] for T in drop.poses[:5]], axis=0)
    views = [inv_T(sample_camera(cfg.camera, target, rng, shade, cam, cfg.object_share)[0])
             for _ in range(5)]
    lights = [pr_lighting(rng, target) if pr else dr_lighting(rng, target, cfg.dr_lights)
              for _ in views]
    bgs = [None if pr else textures.background(rng, width, height, [])[0] for _ in views]
    ctx.close()
    return shade, cam, views, lights, bgs, cfg


def _draw_rows(style: str, width: int, height: int, samples: list[int]) -> None:
    """Seconds per image of each drawer for one view of a scene: the scene's first view
    (pybullet: its bodies built, Cycles: the scene uploaded) apart, then 4 more views."""
    from datagen.render.pybullet_drawer import PybulletDrawer, PybulletSettings

    shade, cam, views, lights, bgs, cfg = _scene(style, width, height)
    head = f"{style} {width}x{height}"
    rng = np.random.default_rng(1)
    w, c, _ = _timed(lambda: [shade.render(cam, T, li, rng, cfg.supersample, bg)
                              for T, li, bg in zip(views[1:], lights[1:], bgs[1:],
                                                   strict=True)])
    print(f"{head} raycast (supersample {cfg.supersample}, shadows): "
          f"{w / 4:6.3f} | {c / 4:6.3f}   (labels' rays alone: "
          f"{_timed(lambda: shade.labels(cam, views[0], False), 3)[1]:.3f} CPU/2)")
    for backend in ("egl", "tiny"):
        for ss in (1, 2):
            try:
                d = PybulletDrawer(PybulletSettings(backend, ss))  # type: ignore[arg-type]
            except RuntimeError as e:
                print(f"{head} pybullet {backend}: unavailable ({e})")
                break
            k0 = d.child_cpu_s
            w0, c0, _ = _timed(lambda d=d: d.draw(shade, cam, views[0], lights[0], 0, bgs[0]))
            k1 = d.child_cpu_s
            w, c, _ = _timed(lambda d=d: [d.draw(shade, cam, T, li, 0, bg) for T, li, bg in
                                          zip(views[1:], lights[1:], bgs[1:], strict=True)])
            k2 = d.child_cpu_s
            print(f"{head} pybullet {backend} supersample {ss}: {w / 4:6.3f} | "
                  f"{c / 4 + (k2 - k1) / 8:6.3f}   (first view, bodies made: {w0:.2f} | "
                  f"{c0 + (k1 - k0) / 2:.2f})")
            d.close()
    try:
        from datagen.render import cycles
        cycles.require_bpy()
    except Exception:  # noqa: BLE001 - bpy missing: run this in .venv-cycles
        print(f"{head} cycles: unavailable (bpy not installed here; .venv-cycles has it)")
        return
    for n in samples:
        rend = cycles.CyclesRenderer(cycles.CyclesSettings(samples=n))
        w0, c0, _ = _timed(lambda rend=rend: rend.render(shade, cam, views[0], lights[0], 1,
                                                         bgs[0]))
        w, c, _ = _timed(lambda rend=rend: rend.render(shade, cam, views[1], lights[1], 2,
                                                       bgs[1]))
        print(f"{head} cycles {n} samples (adaptive 0.05) + OpenImageDenoise: {w:6.2f} | "
              f"{c:6.2f}   (first view of the scene {w0:.2f} | {c0:.2f})")
        rend.close()


def _children_cpu() -> float:
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


#: the stages of a render's work that `Stages` times, as printed
STAGES = ("physics", "scene", "cameras", "label rays", "labels", "raycast", "build", "draw",
          "camera model", "write")


class Stages:
    """CPU seconds of each stage of `run_render`'s work, this process's (all its threads)
    plus its pybullet drawing process's, by wrapping the job's functions while a run lasts.
    A stage's time excludes the wrapped stages inside it. The stages: physics (drop or
    placement), scene (the recorded scene and its ray-casting scene), cameras, label rays
    (the pixel centres' rays of a drawer's labels), labels (masks, amodal masks, visibility
    from those rays), raycast (the ray-cast drawer: colour and its labels' rays in one),
    build (pybullet: the scene's bodies, files and upload), draw (pybullet or Cycles: one
    view), camera model (the colour camera, every renderer), write (PNG encoding and files:
    here on the worker's thread, the background writer's CPU would land in whatever stage
    ran beside it); the rest is records, backgrounds, depth noise and the like."""

    def __init__(self) -> None:
        self.total: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self.drawer: Any = None
        self._stack: list[list] = []  # [stage, start, time of the stages inside]
        self._undo: list[tuple[Any, str, Any]] = []

    def clock(self) -> float:
        child = getattr(self.drawer, "child_cpu_s", 0.0)
        return time.process_time() + child

    def wrap(self, owner: Any, name: str, stage: str) -> None:
        fn = getattr(owner, name)

        def timed(*a: Any, **kw: Any) -> Any:
            self._stack.append([stage, self.clock(), 0.0])
            try:
                return fn(*a, **kw)
            finally:
                st, t0, inner = self._stack.pop()
                took = self.clock() - t0
                self.total[st] += took - inner
                if self._stack:
                    self._stack[-1][2] += took

        self._undo.append((owner, name, owner.__dict__.get(name, fn)))
        setattr(owner, name, timed)

    def __enter__(self) -> Stages:
        import datagen.jobs.render as job
        from datagen.io import images
        from datagen.render.pybullet_drawer import PybulletDrawer
        from datagen.render.recorded import RecordedScene
        from datagen.render.shading import ShadeScene
        from datagen.scene import rgb_sensor

        for owner, name, stage in ((job, "place", "physics"), (job, "shade_scene", "scene"),
                                   (job, "sample_camera", "cameras"),
                                   (RecordedScene, "labels", "label rays"),
                                   (job, "label_view", "labels"),
                                   (ShadeScene, "render", "raycast"),
                                   (PybulletDrawer, "_build", "build"), (job, "_drawn", "draw"),
                                   (rgb_sensor, "apply", "camera model"),
                                   (job, "write_frame", "write")):
            self.wrap(owner, name, stage)
        writer = images.BackgroundWriter  # encode on the calling thread (class doc)
        for name, write in (("png", images.write_png), ("jpg", images.write_jpg)):
            self._undo.append((writer, name, writer.__dict__[name]))
            setattr(writer, name, lambda _s, path, img, *a, _w=write, **kw: _w(path, img, *a, **kw))
        return self

    def __exit__(self, *exc: object) -> None:
        for owner, name, old in reversed(self._undo):
            setattr(owner, name, old)
        self._undo.clear()


def end_to_end(cfg: RenderConfig, out: Path) -> tuple[float, float, dict[str, float]]:
    """(images/s after start-up, wall; CPU s per image after the first scene, over 2; the
    stages' share of that, `Stages`) of `run_render` with 1 worker (in this process): the
    CPU of each scene's `work`, its pybullet process's included."""
    import datagen.jobs.render as job

    per_scene: list[float] = []
    stages: list[dict[str, float]] = []
    work = job.work
    timer = Stages()

    def timed_work(ctx: Any, index: int, streams: Any) -> Any:
        timer.drawer = ctx.drawer
        before = dict(timer.total)
        c = timer.clock()
        rec = work(ctx, index, streams)
        per_scene.append(timer.clock() - c)
        stages.append({k: timer.total[k] - before[k] for k in STAGES})
        return rec

    job.work = timed_work
    try:
        with timer:
            man = run_render(cfg, out, seed=0, workers=1)
    finally:
        job.work = work
    shutil.rmtree(out, ignore_errors=True)
    steady = man["run"].get("steady_items_per_s")
    per_image = cfg.views * 2
    cpu = float(np.mean(per_scene[1:])) / per_image
    split = {k: float(np.mean([st[k] for st in stages[1:]])) / per_image for k in STAGES}
    split["rest"] = cpu - sum(split.values())
    return (steady * cfg.views if steady else float("nan")), cpu, split


def _has_bpy() -> bool:
    try:
        from datagen.render import cycles
        cycles.require_bpy()
    except Exception:  # noqa: BLE001 - bpy missing: run this in .venv-cycles
        return False
    return True


def e2e_rows(sizes: list[tuple[int, int]], scenes: int, rounds: int, supersamples: list[int],
             which: list[str] | None = None) -> None:
    """End-to-end images/s of raycast, pybullet (its default backend, each supersample) and
    Cycles (its defaults, where bpy imports), PR and DR, interleaved (raycast, pybullet,
    raycast, ...) `rounds` times; `which` limits the renderers (raycast, pybullet, cycles).
    Each run is one worker with a 2-worker run's threads (`renderers`), so that CPU / 2 is
    what both cores busy take per image."""
    which = which or ["raycast", "pybullet"] + (["cycles"] if _has_bpy() else [])
    tmp = Path(tempfile.mkdtemp(prefix="bench-render-e2e-"))
    targets = {"dr": 5.0, "pr": 3.0}
    for w, h in sizes:
        for style in ("dr", "pr"):
            base = dict(preset=style, objects_per_scene=(5, 5), distractors_per_scene=(2, 2),
                        views=5, scenes=scenes, width=w, height=h)
            runs = {"raycast": RenderConfig(**base)}  # type: ignore[arg-type]
            if "pybullet" in which:
                for ss in supersamples:
                    runs[f"pybullet s{ss}"] = RenderConfig(**base, renderer="pybullet",
                                                           pybullet={"supersample": ss})
            if "cycles" in which:
                runs["cycles"] = RenderConfig(**base, renderer="cycles")  # type: ignore
            got: dict[str, list[tuple[float, float, dict[str, float]]]] = {k: [] for k in runs}
            for _ in range(rounds):
                for name, cfg in runs.items():
                    got[name].append(end_to_end(cfg, tmp / name.replace(" ", "")))
            ray_rate, ray_cpu = np.median(np.array([g[:2] for g in got["raycast"]]), axis=0)
            for name, vals in got.items():
                rate, cpu = np.median(np.array([g[:2] for g in vals]), axis=0)
                extra = "" if name == "raycast" else (
                    f"  -> {ray_cpu / cpu:.2f}x raycast by CPU, {rate / ray_rate:.2f}x by "
                    f"wall" + (f" (target {targets[style]:.0f}x)" if name.startswith("pyb")
                               else ""))
                print(f"{w}x{h} {style} end to end, {name}: {1 / rate:6.3f} s wall | "
                      f"{cpu:6.3f} CPU/2 per image{extra}  [load {_load()}]")
                split = {k: float(np.median([g[2][k] for g in vals])) for k in vals[0][2]}
                print("    CPU/2 per image by stage: " + ", ".join(
                    f"{k} {v:.3f}" for k, v in split.items() if abs(v) >= 0.0005))
    shutil.rmtree(tmp, ignore_errors=True)


def renderers(samples: list[int], figure: Path | None, sizes: list[tuple[int, int]],
              scenes: int, rounds: int, e2e: bool, which: list[str] | None = None,
              draw_rows: bool = True) -> None:
    """Seconds per image of each colour drawer, PR and DR (module doc), then end to end.
    Everything runs with a 2-worker run's threads (`share_cores(2)`: one llvmpipe,
    ray-casting and BLAS thread per process), what a render that keeps both cores busy
    gives each process."""
    share_cores(2)
    print(f"{os.cpu_count()} CPUs, load average {_load()}; s per image: wall | CPU / 2 "
          "(process CPU time over 2, pybullet's drawing process included)")
    for w, h in sizes if draw_rows else []:
        for style in ("pr", "dr"):
            _draw_rows(style, w, h, samples)
    if e2e:
        e2e_rows(sizes, scenes, rounds, [1, 2], which)
    if figure is not None:
        three_renderers_figure(figure)


def three_renderers_figure(path: Path) -> None:
    """PR and DR views of one scene each from raycast, pybullet (EGL, TinyRenderer) and,
    where bpy is installed, Cycles (16 samples): docs/images/render_three.png."""
    import cv2

    from datagen.render.pybullet_drawer import PybulletDrawer, PybulletSettings

    rows = []
    for style, seed in (("pr", 3), ("dr", 5)):
        shade, cam, views, lights, bgs, cfg = _scene(style, 640, 480, seed)
        T, li, bg = views[0], lights[0], bgs[0]
        tiles = [(shade.render(cam, T, li, np.random.default_rng(0), cfg.supersample,
                               bg).rgb, f"{style.upper()} raycast (default)")]
        for backend in ("egl", "tiny"):
            d = PybulletDrawer(PybulletSettings(backend))  # type: ignore[arg-type]
            tiles.append((d.draw(shade, cam, T, li, 0, bg).rgb, f"pybullet {d.used}"))
            d.close()
        try:
            from datagen.render import cycles
            cycles.require_bpy()
            rend = cycles.CyclesRenderer(cycles.CyclesSettings(samples=16))
            tiles.append((rend.render(shade, cam, T, li, 1, bg).rgb, "cycles, 16 samples"))
            rend.close()
        except Exception:  # noqa: BLE001 - no bpy here
            print("figure: no Cycles column (bpy not installed here)")
        row = []
        for img, name in tiles:
            t = cv2.resize(img[..., ::-1], (400, 300), interpolation=cv2.INTER_AREA)
            (tw, th), _ = cv2.getTextSize(name, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
            cv2.rectangle(t, (0, 0), (tw + 12, th + 12), (30, 30, 30), -1)
            cv2.putText(t, name, (6, th + 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                        cv2.LINE_AA)
            row.append(t)
        rows.append(np.concatenate(row, 1))
    cv2.imwrite(str(path), np.concatenate(rows, 0), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"wrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--renderers", action="store_true",
                    help="only seconds per image of each colour renderer (module doc)")
    ap.add_argument("--samples", default="4,16", help="--renderers: Cycles samples")
    ap.add_argument("--figure", type=Path,
                    help="--renderers: write PR and DR from every renderer here")
    ap.add_argument("--sizes", default="640x480,1280x720", help="--renderers: WxH,...")
    ap.add_argument("--e2e-scenes", type=int, default=4,
                    help="--renderers: scenes per end-to-end run (the first is start-up)")
    ap.add_argument("--no-e2e", action="store_true", help="--renderers: drawing rows only")
    ap.add_argument("--e2e-only", action="store_true",
                    help="--renderers: end-to-end rows only")
    ap.add_argument("--e2e-renderers", default="",
                    help="--renderers: raycast,pybullet,cycles (default: all that import)")
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--views", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3,
                    help="bare, 1-worker and 2-worker runs alternate this many times; "
                         "medians are printed (this machine's speed drifts by 10-20 %%)")
    ap.add_argument("--rss-images", type=int, default=1000)
    ap.add_argument("--lights", type=int, default=2, help="DR lights per view")
    args = ap.parse_args()
    if args.renderers:
        sizes = [tuple(int(v) for v in x.split("x")) for x in args.sizes.split(",")]
        which = [x for x in args.e2e_renderers.split(",") if x] or None
        renderers([int(x) for x in args.samples.split(",") if x], args.figure,
                  sizes, args.e2e_scenes, args.rounds, not args.no_e2e,  # type: ignore[arg-type]
                  which, not args.e2e_only)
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
