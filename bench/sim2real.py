"""Sim-to-real: does a network trained only on `datagen render` output find the objects (or
their affordances) in real RGB-D frames?

1. Renders a training set of the 21 YCB-Video classes (the real clips' meshes from
   REAL/models or `--models DIR`, YCB-Video intrinsics, 0.5-1.2 m, 4-8 objects, Xtion
   depth noise, `--preset pr|dr|mix`; mix: even scenes PR, odd DR, as Tremblay et al.
   2018) with `--set key=value` overrides (cached under outputs/sim2real/).
2. Trains a small U-Net (4 levels, 16-64 channels) per seed on 160x120 inputs
   (`--input depth`: depth, valid mask, height above the RANSAC table plane; `rgb`: the
   colour image alone; `rgbd`: both), for `--task objects` (object vs background) or
   `--task affordances` (per-pixel affordance ids of render's affordance_label images).
3. Scores it on the real YCB-Video clips in REAL/data (Asus Xtion): IoU per clip against
   the dataset's label images, or mIoU against the affordance labels `datagen
   parts-from-poses` makes on the clips (cached); next to the no-learning height rule
   ("valid depth and more than 2 cm above the table plane") and held-out synthetic frames.
   `--test-frames 11-20` scores those frames only; `--bake-frames 1-10` first bakes the
   models' textures from those frames (`datagen bake-textures`) and renders with them.

    pip install -e .[sim2real]            # torch, for this bench only
    .venv/bin/python bench/sim2real.py --input rgb --preset mix --quick
    .venv/bin/python bench/sim2real.py --matrix --test-frames 11-20 --json before.json \
        --figure docs/images/sim2real_colour.png
    .venv/bin/python bench/sim2real.py --compare before.json after.json

A configuration: about 3 minutes of rendering (once, cached) and 3 minutes of training per
seed on two cores; `--quick` (85 frames, 130 steps, 2 seeds) about a third of that.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))

from s2r import data, score  # noqa: E402
from s2r.net import predict, train  # noqa: E402

HEIGHT_RULE = 0.02  # m above the table plane
FULL = {"frames": 170, "steps": 260, "seeds": 3}
QUICK = {"frames": 85, "steps": 130, "seeds": 2}
#: the issue's matrix: (input, preset, task, wants baked textures)
MATRIX = [("depth", "pr", "objects", False), ("rgb", "pr", "objects", False),
          ("rgb", "pr", "objects", True), ("rgb", "dr", "objects", True),
          ("rgb", "mix", "objects", True), ("rgbd", "mix", "objects", True),
          ("rgbd", "mix", "affordances", True)]


@dataclass(frozen=True)
class Run:
    """One configuration of the bench."""

    input: str
    preset: str
    task: str
    models: Path
    textures: str
    real: Path
    frames: int
    views: int
    steps: int
    seeds: int
    overrides: dict
    test_frames: str | None
    bake_frames: str | None
    render_only: bool = False
    #: the render's seed: another draws another training set from the same config (the
    #: seeds' spread is the training's alone; this one shows the data's)
    render_seed: int = 7

    @property
    def row(self) -> str:
        return f"{self.input}/{self.preset} {self.task}"

    @property
    def label(self) -> str:
        seed = "" if self.render_seed == 7 else f", render seed {self.render_seed}"
        return f"{self.row} [{self.textures}{seed}]"


def _split(frames: list[data.Frame]) -> tuple[list[data.Frame], list[data.Frame]]:
    """Training frames and held-out frames (the last seventh of the scenes)."""
    scenes = sorted({f.key for f in frames})
    held = set(scenes[-max(1, len(scenes) // 7):])
    return [f for f in frames if f.key not in held], [f for f in frames if f.key in held]


def _truth(f: data.Frame, task: str) -> np.ndarray:
    return f.mask if task == "objects" else f.aff


def run_config(run: Run) -> tuple[dict, dict[str, list]]:
    """Render (cached), train `run.seeds` networks, score them; the result (JSON-ready) and
    the first seed's real predictions per clip [(colour, prediction, truth)]."""
    t0, c0 = time.perf_counter(), time.process_time()
    classes = (run.real / "classes.txt").read_text().split()
    raw = {**data.BASE, "preset": run.preset, "objects": classes,
           "models": [str(run.models)], "scenes": -(-run.frames // run.views),
           "views": run.views, **run.overrides}
    if "camera" in run.overrides:
        raw["camera"] = {**data.BASE["camera"], **run.overrides["camera"]}
    out, scenes = data.render_set(raw, run.render_seed)
    if run.render_only:
        return {"label": run.label, "out": str(out), "wall_s": time.perf_counter() - t0}, {}
    train_fr, held_fr = _split(data.synthetic_frames(out, run.input, scenes))
    xs = np.stack([f.x for f in train_fr])
    ys = np.stack([_truth(f, run.task) for f in train_fr])
    numbers = (data.frame_numbers(run.test_frames, "--test-frames")
               if run.test_frames else None)
    labels = data.affordance_labels(run.real) if run.task == "affordances" else None
    clips = {c.name: data.real_frames(c, run.input, numbers, labels)
             for c in data.clips_of(run.real)}
    if not all(clips.values()):
        raise data.BenchError(f"--test-frames {run.test_frames}: no such frame in clip(s) "
                              + ", ".join(c for c, fr in clips.items() if not fr))
    n_classes = 1 if run.task == "objects" else score.AFFORDANCES + 1
    res = {"label": run.label, "row": run.row, "input": run.input, "preset": run.preset,
           "task": run.task, "textures": run.textures, "models": str(run.models),
           "real": str(run.real), "bake_frames": run.bake_frames,
           "test_frames": run.test_frames, "render": {"preset": run.preset, **run.overrides},
           "out": str(out), "steps": run.steps, "train_frames": len(xs),
           "held_frames": len(held_fr), "seeds": []}
    res.update(_rule(clips, train_fr, run.task))
    print(_content_line(train_fr + held_fr, clips), flush=True)
    shown: dict[str, list] = {}
    for seed in range(run.seeds):
        t = time.perf_counter()
        net = train(xs, ys, seed, run.steps, n_classes)
        per = _score_seed(net, n_classes, run.task, held_fr, clips)
        per["train_s"] = time.perf_counter() - t
        res["seeds"].append(per)
        if seed == 0:
            shown = {c: [(f.colour, p, _truth(f, run.task)) for f, p in zip(
                fr, predict(net, np.stack([f.x for f in fr]), n_classes), strict=True)]
                for c, fr in clips.items()}
        print(f"seed {seed}: real {per['real']:.3f} ("
              + ", ".join(f"{c} {v:.3f}" for c, v in per["clips"].items())
              + f"), held-out synthetic {per['held_out']:.3f}, {per['train_s']:.0f} s",
              flush=True)
    res["wall_s"], res["cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    return res, shown


def _rule(clips: dict[str, list[data.Frame]], train_fr: list[data.Frame], task: str) -> dict:
    """The height rule per clip; for affordances every pixel it marks gets the affordance
    most common in the synthetic training labels (chosen without looking at real frames)."""
    names = score.affordance_names()
    cls = 1
    if task == "affordances":
        counts = np.bincount(np.concatenate([f.aff.ravel() for f in train_fr]),
                             minlength=score.AFFORDANCES + 1)
        cls = int(np.argmax(counts[1:]) + 1)
    rule = {}
    for name, fr in clips.items():
        counts_ = []
        for f in fr:
            marked = np.nan_to_num(f.height, nan=-1) > HEIGHT_RULE
            pred = marked if task == "objects" else (marked * cls).astype(np.uint8)
            counts_.append(score.frame_counts(pred, _truth(f, task), task))
        rule[name] = score.score(counts_, task)[0]
    return {"rule": rule, "rule_class": names[cls] if task == "affordances" else None}


def _score_seed(net, n_classes: int, task: str, held: list[data.Frame],  # noqa: ANN001
                clips: dict[str, list[data.Frame]]) -> dict:
    def counts(frames: list[data.Frame]) -> list[dict]:
        pred = predict(net, np.stack([f.x for f in frames]), n_classes)
        return [score.frame_counts(p, _truth(f, task), task)
                for p, f in zip(pred, frames, strict=True)]

    per: dict = {"held_out": score.score(counts(held), task)[0], "clips": {}, "counts": {}}
    pooled = []
    for name, fr in clips.items():
        c = counts(fr)
        per["clips"][name] = score.score(c, task)[0]
        per["counts"][name] = {f.key: x for f, x in zip(fr, c, strict=True)}
        pooled += c
    per["real"] = float(np.mean(list(per["clips"].values())))
    if task == "affordances":
        per["per_affordance"] = score.score(pooled, task)[1]
        per["object_iou"] = sum(c["oi"] for c in pooled) / max(sum(c["ou"] for c in pooled), 1)
    return per


def _content_line(syn: list[data.Frame], clips: dict[str, list[data.Frame]]) -> str:
    real = [f for fr in clips.values() for f in fr]
    share = [float(np.mean([f.mask.mean() for f in s])) for s in (syn, real)]
    holes = [float(np.mean([np.isnan(f.height).mean() for f in s])) for s in (syn, real)]
    return (f"{len(syn)} synthetic frames, {len(real)} real test frames; object pixels "
            f"{share[0]:.1%} synthetic, {share[1]:.1%} real; missing depth {holes[0]:.1%} "
            f"synthetic, {holes[1]:.1%} real")


# --- command line ---------------------------------------------------------------------------

def _args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--input", choices=data.INPUTS, default="depth")
    ap.add_argument("--rgb", action="store_true", help="the same as --input rgbd (older name)")
    ap.add_argument("--preset", choices=("pr", "dr", "mix"), default="pr")
    ap.add_argument("--task", choices=("objects", "affordances"), default="objects")
    ap.add_argument("--real", type=Path, default=data.ROOT.parent / "shared" / "data" /
                    "ycbv_real", help="a YCB-Video root (data/, models/, classes.txt)")
    ap.add_argument("--models", type=Path, help="models to render (default REAL/models); "
                    "with --matrix, the models of the rows that want baked textures")
    ap.add_argument("--bake-frames", help="bake textures from these frames of each clip "
                    "(datagen bake-textures) and render with them, e.g. 1-10")
    ap.add_argument("--test-frames", help="score on these frames only, e.g. 11-20 (default: "
                    "all, or those not baked from)")
    ap.add_argument("--quick", action="store_true",
                    help=f"{QUICK['frames']} frames, {QUICK['steps']} steps, "
                         f"{QUICK['seeds']} seeds (ranks configurations as the full run)")
    ap.add_argument("--frames", type=int, help=f"training frames (default {FULL['frames']})")
    ap.add_argument("--views", type=int, default=5)
    ap.add_argument("--seeds", type=int, help=f"default {FULL['seeds']}")
    ap.add_argument("--render-seed", type=int, default=7,
                    help="the render's seed (default 7): another draws another training set "
                         "of the same config, to see the spread over training data")
    ap.add_argument("--steps", type=int, help=f"training steps of batch 8 per seed (default "
                    f"{FULL['steps']}: about 3 minutes on 2 cores)")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (on a machine "
                    "busy with other work, 1 trains faster than 2)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="render config override (YAML value), repeatable")
    ap.add_argument("--matrix", action="store_true", help="run the issue's matrix of "
                    "configurations (--input/--preset/--task ignored)")
    ap.add_argument("--render-only", action="store_true",
                    help="render (and cache) the training sets, train nothing")
    ap.add_argument("--figure", type=Path, help="PNG of real predictions, best and worst clip")
    ap.add_argument("--json", type=Path, help="write the numbers here")
    ap.add_argument("--compare", type=Path, nargs=2, metavar=("A.json", "B.json"),
                    help="print two runs side by side and stop")
    return ap.parse_args(argv)


def _runs(args: argparse.Namespace) -> list[Run]:
    size = {k: getattr(args, k) if getattr(args, k) is not None
            else (QUICK if args.quick else FULL)[k] for k in FULL}
    overrides = {}
    for s in args.set:
        k, _, v = s.partition("=")
        overrides[k] = yaml.safe_load(v)
    if args.render_seed < 0:
        raise data.BenchError(f"--render-seed {args.render_seed}: the seed must be 0 or more")
    for name, path in (("--json", args.json), ("--figure", args.figure)):
        if path is not None and path.resolve().is_relative_to(args.real.resolve()):
            raise data.BenchError(f"{name} {path}: inside the real data {args.real}; "
                                  "write the result elsewhere")
    classes = (args.real / "classes.txt").read_text().split()
    flat_models = args.real / "models"
    test = args.test_frames
    if test is not None:
        data.frame_numbers(test, "--test-frames")  # refused before anything renders
    if args.bake_frames:
        baked = data.frame_numbers(args.bake_frames, "--bake-frames")
        if test is None:
            every = {int(f.name[:6]) for c in data.clips_of(args.real)
                     for f in c.glob("*-depth.png")}
            test = ",".join(str(n) for n in sorted(every - baked))
        overlap = baked & data.frame_numbers(test, "--test-frames")
        if overlap:
            raise data.BenchError(f"--test-frames {test}: frame {min(overlap)} is also in "
                                  f"--bake-frames {args.bake_frames}; no test frame may shape "
                                  "the training data")
        models = data.baked_models(args.real, args.models or flat_models, args.bake_frames)
    else:
        models = args.models or flat_models

    def textures(m: Path) -> str:
        n = len(data.textured_models(m, classes))
        if args.bake_frames and m == models:
            return f"baked {args.bake_frames} ({n}/{len(classes)} textured)"
        return "flat" if n == 0 else f"textured {n}/{len(classes)}"

    base = Run(args.input, args.preset, args.task, models, textures(models), args.real,
               size["frames"], args.views, size["steps"], size["seeds"], overrides, test,
               args.bake_frames, args.render_only, args.render_seed)
    if not args.matrix:
        return [replace(base, input="rgbd") if args.rgb else base]
    runs = []
    for inp, preset, task, wants_baked in MATRIX:
        m = models if wants_baked else flat_models
        label = textures(m)
        if wants_baked and label == "flat":  # before bake-textures: said so in the table
            label = "flat; a baked row, run flat"
        run = replace(base, input=inp, preset=preset, task=task, models=m, textures=label,
                      bake_frames=args.bake_frames if m == models else None)
        if all((r.row, r.models) != (run.row, run.models) for r in runs):  # rgb/pr once
            # when both its rows have the same models
            runs.append(run)
    return runs


def main(argv: list[str] | None = None) -> int:
    args = _args(argv)
    if args.compare:
        print("\n".join(score.compare(*args.compare)))
        return 0
    if not (args.real / "data").is_dir():
        print(f"needs the real clips in {args.real}", file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    try:
        runs = _runs(args)
        results, rows = [], []
        for run in runs:
            print(f"\n== {run.label}", flush=True)
            res, shown = run_config(run)
            if run.render_only:
                print(f"{res['out']}: {res['wall_s']:.0f} s", flush=True)
                continue
            results.append(res)
            print("\n".join(score.report(res)), flush=True)
            if args.figure is not None:
                rows.append(score.figure_row(res, shown))
    except data.BenchError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    wall = time.perf_counter() - t0
    print(f"\n{len(results)} configuration(s) in {wall / 60:.1f} min (wall)\n")
    if not results:
        return 0
    print("\n".join(score.markdown(results)))
    if args.figure is not None:
        score.write_figure(args.figure, rows)
    if args.json is not None:
        doc = {"matrix": results, "wall_s": wall, "argv": sys.argv[1:]} if args.matrix \
            else results[0]
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
