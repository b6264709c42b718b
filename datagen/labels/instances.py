"""Per-instance and per-part labels from one joint render (plus each object's amodal extent)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from datagen.io.masks import bbox_xywh
from datagen.render.pybullet_backend import RenderOutput
from datagen.specs.load import ObjectModel


@dataclass
class Amodal:
    """An object as if alone in the image: its mask and the pixel count of each part.

    Part counts include self-occlusion by the object's other parts (as BOP's `mask/` counts
    the object rendered alone). The mask is kept as a crop: `crop` covers rows v0:v1 and
    columns u0:u1 of an image of size `shape`.
    """

    crop: np.ndarray  # (v1 - v0, u1 - u0) bool
    box: tuple[int, int, int, int]  # (v0, v1, u0, u1), end-exclusive
    shape: tuple[int, int]  # (H, W) of the image
    part_px: np.ndarray  # (n_parts,) int, indexed by part.index

    @property
    def mask(self) -> np.ndarray:
        full = np.zeros(self.shape, bool)
        v0, v1, u0, u1 = self.box
        full[v0:v1, u0:u1] = self.crop
        return full

    @property
    def px(self) -> int:
        return int(self.part_px.sum())

    @property
    def bbox(self) -> list[int]:
        """Tight [x, y, w, h]; [-1, -1, -1, -1] when empty."""
        x, y, w, h = bbox_xywh(self.crop)
        return [x + self.box[2], y + self.box[0], w, h] if w > 0 else [-1, -1, -1, -1]

    @classmethod
    def from_render(cls, solo: RenderOutput, n_parts: int) -> Amodal:
        on = solo.instance > 0
        counts = np.bincount(solo.part[on], minlength=n_parts + 1)[1:n_parts + 1]
        return cls(on, (0, on.shape[0], 0, on.shape[1]), on.shape, counts.astype(np.int64))


@dataclass
class PartLabel:
    part_id: int
    part_name: str
    affordance_id: int
    T_cam_part: np.ndarray  # (4, 4) metres, OpenCV camera frame
    mask: np.ndarray  # (H, W) bool, visible pixels
    px_count_all: int  # pixels of the part when its object is alone (0 if unknown)
    px: int = -1  # visible pixel count (= mask.sum(), kept to avoid recounting)
    bbox: list[int] | None = None  # tight [x, y, w, h] of mask, [-1]*4 when empty

    def __post_init__(self) -> None:
        if self.px < 0:
            self.px = int(self.mask.sum())
        if self.bbox is None:
            self.bbox = bbox_xywh(self.mask)

    @property
    def visib_fract(self) -> float:
        return float(self.px / self.px_count_all) if self.px_count_all else 0.0


@dataclass
class InstanceLabel:
    obj_id: int
    obj_name: str
    T_cam_obj: np.ndarray
    mask: np.ndarray  # visible mask = union of the part masks
    amodal: Amodal | None  # the object alone (None when not known)
    parts: list[PartLabel]
    px: int = -1  # visible pixel count
    bbox: list[int] | None = None  # tight [x, y, w, h] of mask
    px_all: int = -1  # amodal pixel count (-1: unknown)

    def __post_init__(self) -> None:
        if self.px < 0:
            self.px = int(self.mask.sum())
        if self.bbox is None:
            self.bbox = bbox_xywh(self.mask)
        if self.px_all < 0 and self.amodal is not None:
            self.px_all = self.amodal.px

    @property
    def visib_fract(self) -> float:
        return float(self.px / self.px_all) if self.px_all > 0 else 0.0


def _box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(v0, v1, u0, u1), end-exclusive, of the mask's pixels; None when empty."""
    x, y, w, h = bbox_xywh(mask)
    return None if w < 0 else (y, y + h, x, x + w)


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
    Per-part work is done inside the instance's bounding box.
    """
    shape = out.instance.shape
    labels = []
    for i, (m, T) in enumerate(zip(models, T_cam_objs, strict=True)):
        inst = out.instance == i + 1
        if keep is not None and keep[i] is not None:
            inst &= keep[i]
        am = amodal[i] if amodal else None
        box = _box(inst)
        parts = []
        if box is not None:
            v0, v1, u0, u1 = box
            sub, psub = inst[v0:v1, u0:u1], out.part[v0:v1, u0:u1]
        for part in m.parts:
            n_all = int(am.part_px[part.index]) if am is not None else 0
            pm = np.zeros(shape, bool)
            px, bbox = 0, [-1, -1, -1, -1]
            if box is not None:
                crop = sub & (psub == part.index + 1)
                px = int(crop.sum())
                if px:
                    pm[v0:v1, u0:u1] = crop
                    x, y, w, h = bbox_xywh(crop)
                    bbox = [x + u0, y + v0, w, h]
            parts.append(PartLabel(part.id, part.name, part.affordance_id,
                                   T @ part.T_obj_part, pm, n_all, px, bbox))
        bbox_i = [-1, -1, -1, -1] if box is None else \
            [box[2], box[0], box[3] - box[2], box[1] - box[0]]
        labels.append(InstanceLabel(m.id, m.name, T, inst, am, parts, sum(p.px for p in parts),
                                    bbox_i, am.px if am is not None else -1))
    return labels
