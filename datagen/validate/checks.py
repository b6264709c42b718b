"""What `datagen validate` counts: a report of checks and the small type tests it uses."""

from __future__ import annotations

from collections import defaultdict
from typing import TypeGuard

import numpy as np

from datagen.geometry.se3 import check_pose


class Report:
    def __init__(self, limit_per_kind: int = 5) -> None:
        self.failures: list[str] = []
        self.checked = 0
        self._per_kind: dict[str, int] = defaultdict(int)
        self.limit = limit_per_kind

    def check(self, ok: object, kind: str, msg: str) -> bool:
        ok = bool(ok)
        self.checked += 1
        if not ok:
            self._per_kind[kind] += 1
            if self._per_kind[kind] <= self.limit:
                self.failures.append(f"{kind}: {msg}")
        return ok

    def summary(self) -> list[str]:
        extra = [f"{k}: {n - self.limit} more failures not listed"
                 for k, n in self._per_kind.items() if n > self.limit]
        return self.failures + extra


def is_int(v: object) -> TypeGuard[int]:
    return isinstance(v, int) and not isinstance(v, bool)


def is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and bool(np.isfinite(v))


def pose_ok(T: object, where: str, rep: Report) -> bool:
    try:
        A = np.asarray(T, dtype=float)
    except (ValueError, TypeError):
        return rep.check(False, "pose", f"{where}: not a 4x4 matrix of numbers")
    problem = check_pose(A)
    return rep.check(problem is None, "pose", f"{where}: {problem}")
