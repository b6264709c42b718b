"""Throughput of the run backends on this machine: `render` and `transmixup` with the local
pool (1 and N workers) and with a local Ray (N CPUs), all writing the same output.

    .venv/bin/python bench/backends.py [--scenes 8] [--views 5] [--images 2000] [--workers 2]

Prints items/s over the whole run (start-up included) and the steady rate while every
worker is busy, and checks that every backend wrote byte-identical files (TinyRenderer).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from helpers import make_set, tree_digest  # noqa: E402

from datagen.jobs.render import run_render  # noqa: E402
from datagen.jobs.transmixup import run_transmixup  # noqa: E402
from datagen.run.runner import LocalBackend, make_backend  # noqa: E402
from datagen.scene.config import RenderConfig  # noqa: E402
from datagen.transmixup.mix import MixConfig  # noqa: E402


def row(name: str, unit: str, per_item: int, run) -> tuple[str, dict]:  # noqa: ANN001
    t = time.perf_counter()
    man = run()
    wall = time.perf_counter() - t
    stats = man["run"]
    steady = stats.get("steady_items_per_s")
    steady_s = f"{steady * per_item:7.1f}" if steady else "      -"
    print(f"  {name:<16} {stats['items'] * per_item / wall:7.1f} {unit}/s overall | "
          f"{steady_s} {unit}/s steady")
    return name, man


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--views", type=int, default=5)
    ap.add_argument("--images", type=int, default=2000, help="transmixup images")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-backends-"))
    n = args.workers
    backends = {"local, 1 worker": LocalBackend(1), f"local, {n} workers": LocalBackend(n),
                f"ray, {n} CPUs": make_backend("ray", n)}
    try:
        cfg = RenderConfig(scenes=args.scenes, views=args.views)
        print(f"render: {args.scenes} scenes x {args.views} views, 640x480, mix")
        outs = {}
        for name, backend in backends.items():
            out = tmp / f"render-{len(outs)}"
            row(name, "images", args.views,
                lambda o=out, b=backend: run_render(cfg, o, 0, backend=b))
            outs[name] = tree_digest(out)
        print("  byte-identical across backends:", len({str(d) for d in outs.values()}) == 1)
        coco = make_set(tmp / "src", n_images=3, w=640, h=480)
        mix = MixConfig(coco=str(coco), shots=3, num_images=args.images)
        print(f"transmixup: {args.images} images, 640x480, K ~ U{{1..5}}")
        outs = {}
        for name, backend in backends.items():
            out = tmp / f"mix-{len(outs)}"
            row(name, "images", 1, lambda o=out, b=backend: run_transmixup(mix, o, 0, backend=b))
            outs[name] = tree_digest(out)
        print("  byte-identical across backends:", len({str(d) for d in outs.values()}) == 1)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
