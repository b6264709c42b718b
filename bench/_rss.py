"""Resident-memory sampling shared by the benchmarks."""

from __future__ import annotations

import os
import threading
import time


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


class RssSampler:
    """`with RssSampler() as s: ...` samples this process's RSS every `period` seconds."""

    def __init__(self, period: float = 1.0) -> None:
        self.period = period
        self.samples: list[tuple[float, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        t0 = time.time()
        while not self._stop.wait(self.period):
            self.samples.append((time.time() - t0, rss_mb()))

    def __enter__(self) -> RssSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def report(self) -> str:
        """RSS at 10/25/50/75 % of the run and at its end, and the end relative to 10 %."""
        s = self.samples or [(0.0, rss_mb())]
        picks = [s[int(len(s) * q)] for q in (0.1, 0.25, 0.5, 0.75)] + [s[-1]]
        ref = picks[0][1]
        return ("RSS " + ", ".join(f"{mb:.0f} MB @ {t:.0f}s" for t, mb in picks) +
                f"; last vs 10 %: {100 * (picks[-1][1] - ref) / ref:+.1f} %")
