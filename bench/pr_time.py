"""Time per PR image at default settings, this tree against an older checkout (issue 38:
"the time per PR image stays within 1.5x of today's at default settings").

Runs `datagen render --preset pr --scenes S --views V --seed 1 --workers 1` (640 x 480,
every default: placement, the YCB-Video camera hold where it applies, soft shadows, detailed
backgrounds, the colour camera) from this tree and from `--baseline`, interleaved
`--rounds` times, each into a fresh folder, with the same Python (this venv; the baseline's
tree first on PYTHONPATH). Prints per run the wall seconds and the CPU seconds of the
process and its children (user + sys), then the medians and their ratios. CPU time is the
number to compare on a shared machine; the load average is printed beside it.

    .venv/bin/python bench/pr_time.py --baseline /tmp/dg-d4858c0 [--rounds 2] [--scenes 4]

A baseline is a checkout of datagen: `git worktree add /tmp/dg-d4858c0 d4858c0` (the main
before issue 38).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def one_run(tree: Path, scenes: int, views: int) -> tuple[float, float]:
    """(wall s, CPU s) of one render from `tree` into a fresh folder."""
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, PYTHONPATH=str(tree))
        cmd = [sys.executable, "-m", "datagen", "render", "--preset", "pr", "--scenes",
               str(scenes), "--views", str(views), "--seed", "1", "--workers", "1", "--out",
               str(Path(tmp) / "out")]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def median(xs: list[float]) -> float:
    s = sorted(xs)
    return s[len(s) // 2] if len(s) % 2 else 0.5 * (s[len(s) // 2 - 1] + s[len(s) // 2])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, required=True, help="an older datagen checkout")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--views", type=int, default=5)
    args = ap.parse_args()
    if not (args.baseline / "datagen" / "__init__.py").is_file():
        print(f"error: --baseline {args.baseline} is not a datagen checkout", file=sys.stderr)
        sys.exit(2)
    if args.rounds < 1 or args.scenes < 1 or args.views < 1:
        print("error: --rounds, --scenes and --views must be at least 1", file=sys.stderr)
        sys.exit(2)
    trees = {"this tree": REPO, "baseline": args.baseline.resolve()}
    runs: dict[str, list[tuple[float, float]]] = {k: [] for k in trees}
    images = args.scenes * args.views
    for r in range(args.rounds):
        for name, tree in trees.items():
            wall, cpu = one_run(tree, args.scenes, args.views)
            runs[name].append((wall, cpu))
            print(f"round {r + 1} {name:9s}: {wall:6.2f} s wall, {cpu:6.2f} s CPU "
                  f"(load {os.getloadavg()[0]:.1f})", flush=True)
    med = {k: (median([w for w, _ in v]), median([c for _, c in v])) for k, v in runs.items()}
    for name, (w, c) in med.items():
        print(f"{name:9s}: median {w:6.2f} s wall, {c:6.2f} s CPU for {images} images "
              f"({w / images:.3f} s wall, {c / images:.3f} s CPU per image, start-up included)")
    (w1, c1), (w0, c0) = med["this tree"], med["baseline"]
    print(f"ratio this tree / baseline: {w1 / w0:.2f}x wall, {c1 / c0:.2f}x CPU "
          f"(target <= 1.5x)")


if __name__ == "__main__":
    main()
