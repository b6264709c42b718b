"""Per-instance and per-part labels from one joint render (and optional per-object renders)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from datagen.render.pybullet_backend import RenderOutput
from datagen.specs.load import ObjectModel


@dataclass
class PartLabel:
    part_id: int
    part_name: str
    affordance_id: int
    T_cam_part: np.ndarray  # (4, 4) metres, OpenCV camera frame
    mask: np.ndarray  # (H, W) bool, visible pixels
    px_count_all: int  # pixels of the part when its object is rendered alone (0 if unknown)

    @property
    def visib_fract(self) -> float:
        return float(self.mask.sum() / self.px_count_all) if self.px_count_all else 0.0


@dataclass
class InstanceLabel:
    obj_id: int
    obj_name: str
    T_cam_obj: np.ndarray
    mask: np.ndarray  # visible mask = union of the part masks
    amodal: np.ndarray | None  # the object rendered alone (None when not rendered)
    parts: list[PartLabel]

    @property
    def visib_fract(self) -> float:
        if self.amodal is None or not self.amodal.any():
            return 0.0
        return float(self.mask.sum() / self.amodal.sum())


def instance_labels(
    out: RenderOutput,
    models: Sequence[ObjectModel],
    T_cam_objs: Sequence[np.ndarray],
    alone: Sequence[RenderOutput] = (),
    keep: Sequence[np.ndarray | None] | None = None,
) -> list[InstanceLabel]:
    """Labels for instance i = render value i + 1.

    `keep[i]` (optional, bool (H, W)) is ANDed into every mask of instance i — e.g. a
    dataset's own visible mask, so occluders without a model still occlude. Part masks are
    disjoint by construction (one id per pixel) and their union is the object mask.
    """
    labels = []
    for i, (m, T) in enumerate(zip(models, T_cam_objs, strict=True)):
        inst = out.instance == i + 1
        if keep is not None and keep[i] is not None:
            inst &= keep[i]
        solo = alone[i] if alone else None
        parts = []
        for part in m.parts:
            pm = inst & (out.part == part.index + 1)
            n_all = int(((solo.instance > 0) & (solo.part == part.index + 1)).sum()) if solo else 0
            parts.append(PartLabel(part.id, part.name, part.affordance_id,
                                   T @ part.T_obj_part, pm, n_all))
        labels.append(InstanceLabel(m.id, m.name, T, inst,
                                    (solo.instance > 0) if solo else None, parts))
    return labels
