"""Soak test: a long run with --workers 2, killed (SIGKILL of the main process, as a user or
a scheduler would) and resumed three times at random moments, must end byte-identical to an
uninterrupted run, with flat memory and no worker process left behind.

    .venv/bin/python bench/soak.py                      # 20,000 transmixup images
    .venv/bin/python bench/soak.py --job render --items 1000   # 1,000 scenes x 5 views

Prints the rate, the kill points, the resident memory of the whole process tree (main +
workers) over the uninterrupted run, and whether the two outputs are identical.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from helpers import make_set, tree_digest  # noqa: E402


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def tree(pid: int) -> list[int]:
    """pid and all its descendants."""
    todo, seen = [pid], []
    while todo:
        p = todo.pop()
        seen.append(p)
        todo += _children(p)
    return seen


def rss_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return 0.0


class TreeRss:
    """RSS of a process tree every `period` s: (t, main MB, total MB, processes)."""

    def __init__(self, pid: int, period: float = 1.0) -> None:
        self.pid, self.period = pid, period
        self.samples: list[tuple[float, float, float, int]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        t0 = time.time()
        while not self._stop.wait(self.period):
            pids = tree(self.pid)
            self.samples.append((time.time() - t0, rss_mb(self.pid),
                                 sum(rss_mb(p) for p in pids), len(pids)))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def report(self) -> str:
        """Total RSS while the workers run (at 10 %, 50 % and the end of that phase), and
        the main process's peak (the merge runs there after the workers exit)."""
        n = max((x[3] for x in self.samples), default=0)
        work = [x for x in self.samples if x[3] == n]
        if len(work) < 4:
            return "too short to sample"
        picks = [work[int(len(work) * q)] for q in (0.1, 0.5)] + [work[-1]]
        rows = ", ".join(f"{tot:.0f} MB @ {t:.0f}s" for t, _, tot, _ in picks)
        growth = 100 * (picks[-1][2] - picks[0][2]) / picks[0][2]
        peak = max(x[1] for x in self.samples)
        return (f"{n} processes: {rows} (end vs 10 %: {growth:+.1f} %); main process peak "
                f"{peak:.0f} MB (merge included)")


def command(job: str, src: Path, items: int, out: Path) -> list[str]:
    base = [sys.executable, "-m", "datagen"]
    if job == "transmixup":
        return base + ["transmixup", str(src), "--shots", "3", "--num-images", str(items),
                       "--out", str(out), "--workers", "2"]
    return base + ["render", "--scenes", str(items), "--views", "5", "--renderer", "tiny",
                   "--out", str(out), "--workers", "2"]


def done(out: Path) -> int:
    return len(list((out / ".done").glob("0*.json")))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--job", choices=["transmixup", "render"], default="transmixup")
    ap.add_argument("--items", type=int, default=20000)
    ap.add_argument("--kills", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0, help="where the kills fall")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="soak-"))
    os.environ.setdefault("DATAGEN_CACHE", str(tmp / "cache"))
    src = make_set(tmp / "src", n_images=3, w=640, h=480)
    try:
        # the same --out name for both runs (the command line is part of the data)
        ref_dir, run_dir = tmp / "ref", tmp / "killed"
        ref_dir.mkdir()
        run_dir.mkdir()
        t0 = time.time()
        proc = subprocess.Popen(command(args.job, src, args.items, Path("ds")), cwd=ref_dir,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        rss = TreeRss(proc.pid)
        proc.wait()
        rss.stop()
        wall = time.time() - t0
        assert proc.returncode == 0, proc.returncode
        print(f"{args.job}: {args.items} items, 2 workers, uninterrupted: {wall:.0f} s "
              f"({args.items / wall:.1f} items/s incl. start-up and merge)")
        print(f"  memory: {rss.report()}")
        rng = np.random.default_rng(args.seed)
        marks = sorted(int(f * args.items) for f in rng.uniform(0.05, 0.95, args.kills))
        out = run_dir / "ds"
        t0 = time.time()
        for k, mark in enumerate(marks):
            cmd = command(args.job, src, args.items, Path("ds")) + (["--resume"] if k else [])
            proc = subprocess.Popen(cmd, cwd=run_dir, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
            while done(out) < mark and proc.poll() is None:
                time.sleep(0.02)
            pids = tree(proc.pid)
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            time.sleep(2.0)  # workers notice their parent is gone
            left = [p for p in pids[1:] if Path(f"/proc/{p}").exists() and
                    "python" in Path(f"/proc/{p}/cmdline").read_text(errors="replace")]
            print(f"  kill {k + 1}: at {done(out)} done items (aimed at {mark}); "
                  f"processes left behind: {len(left)}")
            for p in left:
                os.kill(p, signal.SIGKILL)
        proc = subprocess.run(command(args.job, src, args.items, Path("ds")) + ["--resume"],
                              cwd=run_dir, capture_output=True)
        assert proc.returncode == 0, proc.stderr.decode()[-2000:]
        print(f"  killed {args.kills}x and resumed: {time.time() - t0:.0f} s in all")
        a, b = tree_digest(out), tree_digest(ref_dir / "ds")
        print(f"  byte-identical to the uninterrupted run: {a == b} ({len(a)} files)")
        if a != b:
            print("  differ:", sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k)))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
