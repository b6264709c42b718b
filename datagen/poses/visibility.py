"""Visibility of rendered pixels against a dataset's measured depth (BOP's 'bop19' rule)."""

from __future__ import annotations

import numpy as np


def depth_test(measured_m: np.ndarray, rendered_m: np.ndarray, drawn: np.ndarray,
               delta_mm: float, ray_norm: np.ndarray) -> tuple[np.ndarray, dict]:
    """A rendered pixel stays where (rendered - measured distance along the ray) <= delta or
    the measurement is missing (0: unknown depth is not occlusion). Depths are z-depths in
    metres; `ray_norm` is |ray| per pixel for z = 1. Returns (ok mask, report)."""
    missing = measured_m <= 0
    diff_mm = (rendered_m - measured_m) * ray_norm * 1000.0
    ok = missing | (diff_mm <= delta_mm)
    report = {"delta_mm": delta_mm, "px_tested": int((drawn & ~missing).sum()),
              "px_missing_depth": int((drawn & missing).sum()),
              "px_removed": int((drawn & ~ok).sum())}
    return ok, report
