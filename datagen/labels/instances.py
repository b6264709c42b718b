"""Per-instance and per-part labels from one joint render (plus each object's amodal extent).

Every mask is a `CropMask` (datagen.masks): the renderer's full-image id buffers are cut once
per instance, at its box, and the crops travel unchanged to the writers.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from datagen.masks import Box, CropMask, tight_box
from datagen.render.output import RenderOutput
from datagen.specs.load import ObjectModel


@dataclass
class Amodal:
    """An object as if alone in the image: its mask and the pixel count of each part.

    Part counts include self-occlusion by the object's other parts (as BOP's `mask/` counts
    the object rendered alone).
    """

    mask: CropMask  # in the image
    part_px: np.ndarray  # (n_parts,) int, indexed by part.index: the whole silhouette's
    #: the box (datagen.masks convention) of the whole silhouette, which may extend beyond
    #: the image; None: the silhouette is inside the image (the box of `mask`)
    box_all: Box | None = None

    @property
    def px(self) -> int:
        """Pixels of the whole silhouette, in the image or beyond it (BOP's px_count_all)."""
        return int(self.part_px.sum())

    def widened(self, part_px_outside: np.ndarray, box_outside: Box | None) -> Amodal:
        """This silhouette with the pixels beyond the image added (AmodalCompleter.outside)."""
        if box_outside is None:
            return self
        boxes = [box_outside] + ([self.mask.box] if self.mask.area else [])
        box = (min(b[0] for b in boxes), min(b[1] for b in boxes),
               max(b[2] for b in boxes), max(b[3] for b in boxes))
        return Amodal(self.mask, self.part_px + part_px_outside, box)

    @classmethod
    def from_render(cls, solo: RenderOutput, n_parts: int) -> Amodal:
        on = solo.instance > 0
        counts = np.bincount(solo.part[on], minlength=n_parts + 1)[1:n_parts + 1]
        return cls(CropMask.from_full(on), counts.astype(np.int64))


@dataclass
class PartLabel:
    part_id: int
    part_name: str
    affordance_id: int
    T_cam_part: np.ndarray  # (4, 4) metres, OpenCV camera frame
    mask: CropMask  # visible pixels
    px_count_all: int  # pixels of the part when its object is alone (0 if unknown)

    @property
    def px(self) -> int:
        return self.mask.area

    @property
    def visib_fract(self) -> float:
        return float(self.px / self.px_count_all) if self.px_count_all else 0.0


@dataclass
class InstanceLabel:
    obj_id: int
    obj_name: str
    T_cam_obj: np.ndarray
    mask: CropMask  # visible mask = union of the part masks
    amodal: Amodal | None  # the object alone (None when not known)
    parts: list[PartLabel]

    @property
    def px(self) -> int:
        return self.mask.area

    @property
    def px_all(self) -> int:
        """Amodal pixel count (-1: unknown)."""
        return self.amodal.px if self.amodal is not None else -1

    @property
    def visib_fract(self) -> float:
        return float(self.px / self.px_all) if self.px_all > 0 else 0.0

    def affordance_masks(self) -> dict[int, CropMask]:
        """Affordance id -> union of this instance's visible parts with that affordance."""
        by_aff: dict[int, list[CropMask]] = {}
        for p in self.parts:
            if p.px:
                by_aff.setdefault(p.affordance_id, []).append(p.mask)
        return {a: CropMask.union(ms) for a, ms in sorted(by_aff.items())}


def instance_labels(
    out: RenderOutput,
    models: Sequence[ObjectModel],
    T_cam_objs: Sequence[np.ndarray],
    amodal: Sequence[Amodal] = (),
    keep: Sequence[np.ndarray | None] | None = None,
) -> list[InstanceLabel]:
    """Labels for instance i = render value i + 1.

    `keep[i]` (optional, bool (H, W)) is ANDed into every mask of instance i — e.g. a
    dataset's own visible mask, so occluders without a model still occlude. Part masks are
    disjoint by construction (one id per pixel) and their union is the object mask.
    Per-part work is done inside the instance's box.
    """
    shape = (int(out.instance.shape[0]), int(out.instance.shape[1]))
    labels = []
    for i, (m, T) in enumerate(zip(models, T_cam_objs, strict=True)):
        inst = out.instance == i + 1
        if keep is not None and keep[i] is not None:
            inst &= keep[i]
        am = amodal[i] if amodal else None
        box = tight_box(inst)
        if box is None:
            mask = CropMask.empty(shape)
        else:
            x0, y0, x1, y1 = box
            mask = CropMask(inst[y0:y1, x0:x1], box, shape, None, True)  # a tight box
            psub = out.part[y0:y1, x0:x1]
        parts = []
        for part in m.parts:
            n_all = int(am.part_px[part.index]) if am is not None else 0
            pm = CropMask.empty(shape) if box is None else \
                CropMask(mask.crop & (psub == part.index + 1), mask.box, shape).tight()
            parts.append(PartLabel(part.id, part.name, part.affordance_id,
                                   T @ part.T_obj_part, pm, n_all))
        labels.append(InstanceLabel(m.id, m.name, T, mask, am, parts))
    return labels
