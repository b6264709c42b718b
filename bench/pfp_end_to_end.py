"""parts-from-poses as users run it: `datagen parts-from-poses` end to end, start-up
included, on real YCB-Video frames — this tree against an older checkout (`--baseline`).

The frames are ../shared/data/ycbv_real's 40 real frames (640x480, Xtion depth), repeated
as further videos up to --frames (the same YCB-Video layout, hard links). Each command runs
as its own process, --repeat times; the minimum wall time counts (the CPU is shared: the
load is printed). Reported, with the issue's targets:

- end to end, 1 worker, --frames frames: this tree and the baseline (target >= 3x);
- a run's fixed cost: a 1-frame run (target < 1 s);
- steady state of 1 and 2 workers (in-process, the run's own steady rate over
  --steady-frames frames; target 2 workers >= 1.8x 1 worker);
- the peak RSS of each end-to-end run (VmHWM of the process).

    .venv/bin/python bench/pfp_end_to_end.py [--baseline /tmp/dg-1215] [--frames 60]

A baseline is a checkout of datagen (e.g. `git worktree add /tmp/dg-1215 c7b6e73`, the last
commit of 2026-12-15); it runs with PYTHONPATH=DIR and its own shipped specs.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
REAL = REPO.parent / "shared" / "data" / "ycbv_real"


def build(root: Path, n: int) -> None:
    """A YCB-Video tree of `n` frames: the real videos, then copies of them (links)."""
    videos = sorted(p for p in (REAL / "data").iterdir() if p.is_dir())
    frames = [(v, sorted(v.glob("*-meta.mat"))) for v in videos]
    (root / "image_sets").mkdir(parents=True)
    shutil.copytree(REAL / "models", root / "models", copy_function=os.link)
    shutil.copy(REAL / "classes.txt", root / "classes.txt")
    keys: list[str] = []
    k = 0
    while len(keys) < n:
        src, metas = frames[k % len(frames)]
        dst = root / "data" / f"{k:04d}"
        dst.mkdir(parents=True)
        for m in metas[:n - len(keys)]:
            stem = m.name.removesuffix("-meta.mat")
            for f in src.glob(f"{stem}-*"):
                os.link(f, dst / f.name)
            keys.append(f"{k:04d}/{stem}")
        k += 1
    (root / "image_sets" / "bench.txt").write_text("".join(f"{x}\n" for x in keys))


def timed(code: Path, ds: Path, out: Path, *args: str) -> tuple[float, float, float]:
    """(wall s, CPU s, peak RSS MB) of `python -m datagen parts-from-poses` from `code`."""
    shutil.rmtree(out, ignore_errors=True)
    env = {**os.environ, "PYTHONPATH": str(code)}
    log = out.with_name("stderr.txt")
    with open(log, "w") as err:
        t = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "datagen", "parts-from-poses", str(ds),
                                 "--split", "bench", "--out", str(out), *args], env=env,
                                stdout=subprocess.DEVNULL, stderr=err, cwd="/")
        peak = 0
        while True:
            pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            try:  # the child's own peak (VmHWM), read while it runs
                for line in Path(f"/proc/{proc.pid}/status").read_text().splitlines():
                    if line.startswith("VmHWM:"):
                        peak = max(peak, int(line.split()[1]))
            except OSError:
                pass
            time.sleep(0.01)
        wall = time.perf_counter() - t
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise SystemExit(f"{code}: exit {proc.returncode}\n{log.read_text()[-2000:]}")
    return wall, ru.ru_utime + ru.ru_stime, peak / 1024


def best(runs: list[tuple[float, float, float]]) -> tuple[float, float, float]:
    return min(runs)


def steady(ds: Path, tmp: Path, n: int, workers: int) -> float:
    """The run's own steady rate (frames/s once every worker is past its first frame)."""
    from datagen.jobs.parts_from_poses import PfpConfig, run_parts_from_poses

    cfg = PfpConfig(dataset=str(ds), specs=str(REPO / "part_specs"), split="bench",
                    frames=f"0:{n}")
    out = tmp / f"steady{workers}"
    shutil.rmtree(out, ignore_errors=True)
    man = run_parts_from_poses(cfg, out, workers=workers)
    shutil.rmtree(out, ignore_errors=True)
    return float(man["run"]["steady_items_per_s"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--baseline", type=Path, help="an older datagen checkout to compare")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--steady-frames", type=int, default=240)
    args = ap.parse_args()
    if not REAL.is_dir():
        raise SystemExit(f"{REAL} is absent: no real frames")
    tmp = Path(tempfile.mkdtemp(prefix="bench-pfp-e2e-"))
    try:
        ds = tmp / "ycbv"
        build(ds, max(args.frames, args.steady_frames))
        sel = ["--frames", f"0:{args.frames}"]
        print(f"{args.frames} real YCB-Video frames, 640x480, 1 worker; {os.cpu_count()} CPUs, "
              f"load {os.getloadavg()[0]:.1f}; min of {args.repeat} runs (wall s, CPU s, "
              "peak RSS MB)")
        codes = [("this tree", REPO)] + ([("baseline", args.baseline)] if args.baseline
                                         else [])
        e2e: dict[str, list] = {name: [] for name, _ in codes}
        for _ in range(args.repeat):  # interleaved, so both see the same load
            for name, code in codes:
                e2e[name].append(timed(code, ds, tmp / "out", *sel))
        for name, code in codes:
            w, c, r = best(e2e[name])
            print(f"  {name:10s} {code}: {w:5.2f} s ({args.frames / w:5.1f} frames/s), "
                  f"CPU {c:5.2f} s, RSS {r:4.0f} MB")
        if args.baseline:
            ratio = best(e2e["baseline"])[0] / best(e2e["this tree"])[0]
            print(f"  end to end: {ratio:.2f}x the baseline (target >= 3x)")
        one = best([timed(REPO, ds, tmp / "out", "--frames", "0")
                    for _ in range(args.repeat)])
        print(f"fixed cost (a 1-frame run, end to end): {one[0]:.2f} s (target < 1 s)")
        s1 = steady(ds, tmp, args.steady_frames, 1)
        s2 = steady(ds, tmp, args.steady_frames, 2)
        print(f"steady state, {args.steady_frames} frames: 1 worker {s1:.1f} frames/s, "
              f"2 workers {s2:.1f} frames/s = {s2 / s1:.2f}x (target >= 1.8x)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
