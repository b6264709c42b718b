"""BOP'19's counting, as bop_toolkit's eval_calc_scores.py and pose_matching.py do it: which
true instances are targets, and how estimates are matched to them per threshold."""

from __future__ import annotations

import numpy as np

from datagen.errors import InputError
from datagen.io.bop import load_scene_gt_info
from datagen.io.readers import FrameRef, Reader, strict_int
from datagen.paths import read_json


def greedy_matches(E: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """Per threshold, how many estimates (rows, in score order) bop_toolkit's
    pose_matching.match_poses matches: each estimate in turn takes the not yet matched
    true instance (column) with the least error below the threshold (strictly)."""
    out = np.zeros(len(thresholds))
    for k, th in enumerate(thresholds):
        taken: set[int] = set()
        for row in E:
            best, best_err = -1, th
            for c, err in enumerate(row):
                if c not in taken and err < best_err:
                    best, best_err = c, err
            if best >= 0:
                taken.add(best)
                out[k] += 1
    return out


class BopTargets:
    """Which true instances the BOP recalls count, as bop_toolkit's eval_calc_scores.py does
    for BOP'19 (visib_gt_min -1): with a test_targets_bop19.json in a BOP GT, per image and
    object the inst_count most visible instances (visib_fract of scene_gt_info.json); else
    every instance."""

    def __init__(self, reader: Reader) -> None:
        self.reader = reader
        self.counts: dict[tuple[int, int, int], int] | None = None
        self.source = "every instance"
        path = reader.root / "test_targets_bop19.json"
        if reader.layout == "bop" and path.is_file():
            data = read_json(path, "test_targets_bop19.json")
            if not isinstance(data, list):
                raise InputError("expected a list of {scene_id, im_id, obj_id, inst_count}",
                                 path)
            self.counts = {}
            for k, t in enumerate(data):
                try:
                    sid, im, oid = (strict_int(t[f], f, path) for f in ("scene_id", "im_id",
                                                                        "obj_id"))
                    self.counts[(sid, im, oid)] = strict_int(t["inst_count"], "inst_count",
                                                             path)
                except (KeyError, TypeError):
                    raise InputError(f"entry {k}: needs scene_id, im_id, obj_id and "
                                     "inst_count", path) from None
            self.source = ("test_targets_bop19.json: per image and object the inst_count most "
                           "visible instances")
        self._visib: dict[int, dict[int, list[dict]]] = {}

    def valid(self, ref: FrameRef, objects: list[str], key: str) -> list[bool]:
        """For the instances of `key` in the frame (in scene_gt order): counted or not."""
        mine = [g for g, o in enumerate(objects) if o == key]
        if self.counts is None:
            return [True] * len(mine)
        k = self.counts.get((ref.scene_id, ref.im_id, int(key)), 0)
        info = self._info(ref.scene_id).get(ref.im_id, [])
        visib = [float(info[g].get("visib_fract", 0.0)) if g < len(info) else 0.0
                 for g in mine]  # (load_scene_gt_info checked them: finite numbers)
        order = sorted(range(len(mine)), key=lambda i: -visib[i])  # stable, as BOP's
        keep = set(order[:k])
        return [i in keep for i in range(len(mine))]

    def _info(self, scene_id: int) -> dict[int, list[dict]]:
        if scene_id not in self._visib:
            p = self.reader.root / self.reader.split / f"{scene_id:06d}" / "scene_gt_info.json"
            self._visib[scene_id] = load_scene_gt_info(p) if p.is_file() else {}
        return self._visib[scene_id]
