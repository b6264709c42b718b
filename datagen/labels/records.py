"""The records a worker hands to the merge step: one typed structure per item, written as
the item's done record (JSON) and read back in item order.

Masks arrive in their final form (the run's COCO mask format, area and box computed from the
crop in the worker), and affordance unions are made in the worker, so the merge step only
assigns ids and writes files. No COCO ids appear here: they are given in item order at the
merge, so the result does not depend on which worker produced which item.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, NotRequired, TypedDict

import numpy as np

from datagen.labels.instances import InstanceLabel
from datagen.masks import CropMask

MaskFormat = Literal["rle", "polygon"]
Matrix = list[list[float]]


class MaskRecord(TypedDict):
    segmentation: dict | list  # COCO RLE (str counts) or polygons, per the run's format
    area: int  # pixel count of the mask
    bbox: list[float]  # COCO [x, y, w, h] of the mask's pixels


class PartRecord(TypedDict):
    part_id: int
    part_name: str
    affordance_id: int
    T_cam_part: Matrix
    px_count_all: int
    px_count_visib: int
    visib_fract: float | None  # None when the amodal extent is unknown
    mask: MaskRecord | None  # None when no pixel is visible


class AffordanceRecord(TypedDict):
    affordance_id: int
    mask: MaskRecord  # union of the instance's visible parts with this affordance


class InstanceRecord(TypedDict):
    obj_id: int
    obj_name: str
    T_cam_obj: Matrix
    px_count_all: int
    px_count_visib: int
    visib_fract: float | None
    bbox_obj: list[int]  # BOP [x, y, w, h] of the amodal mask ([-1]*4 when empty)
    bbox_visib: list[int]
    mask: MaskRecord | None
    parts: list[PartRecord]
    affordances: list[AffordanceRecord]


class FrameRecord(TypedDict):
    """One labelled image. `files` maps roles ("rgb", "depth", "part_label", ...) to paths
    relative to the output root (parts-from-poses: "rgb" relative to the dataset)."""

    index: int
    scene_id: int
    im_id: int
    width: int
    height: int
    files: dict[str, str]
    cam_K: list[float]  # 9 numbers, row-major, pixels
    depth_scale: float
    instances: list[InstanceRecord]
    # command-specific extras
    T_cam_world: NotRequired[Matrix]
    camera: NotRequired[dict[str, float]]  # render: the sampled yaw/pitch/distance/roll
    style: NotRequired[str]  # render: pr or dr
    background: NotRequired[str]
    lights: NotRequired[int]
    pair_im_id: NotRequired[int]  # render --preset pair: the twin view's im_id
    frame: NotRequired[str]  # parts-from-poses: the dataset's frame key
    depth_test: NotRequired[dict | None]
    dataset_mask_iou: NotRequired[list[float]]
    models: NotRequired[dict[str, dict]]


class SkippedRecord(TypedDict):
    """A frame left out (parts-from-poses --skip-bad)."""

    index: int
    frame: str
    skipped: str  # the reason, one line


class SceneRecord(TypedDict):
    """One `render` item: a physics drop and its views."""

    index: int
    scene_id: int
    style: str  # pr, dr or pair
    objects: list[str]
    distractors: list[str]
    physics: dict[str, float]
    T_world_objs: list[Matrix]
    views: list[FrameRecord]


def pose_list(T: np.ndarray) -> Matrix:
    return [[float(x) for x in row] for row in np.asarray(T)]


def mask_record(m: CropMask, fmt: MaskFormat) -> MaskRecord | None:
    """The COCO form of a mask, from its crop; None for an empty mask."""
    m = m.tight()
    if m.area == 0:
        return None
    x, y, w, h = m.bbox
    seg = m.rle() if fmt == "rle" else m.polygons()
    return {"segmentation": seg, "area": m.area,
            "bbox": [float(x), float(y), float(w), float(h)]}


def instance_record(lab: InstanceLabel, fmt: MaskFormat) -> InstanceRecord:
    known = lab.amodal is not None
    parts: list[PartRecord] = [
        {"part_id": p.part_id, "part_name": p.part_name, "affordance_id": p.affordance_id,
         "T_cam_part": pose_list(p.T_cam_part), "px_count_all": p.px_count_all,
         "px_count_visib": p.px, "visib_fract": p.visib_fract if known else None,
         "mask": mask_record(p.mask, fmt)}
        for p in lab.parts]
    affs: list[AffordanceRecord] = []
    for aff_id, m in lab.affordance_masks().items():
        rec = mask_record(m, fmt)
        if rec is not None:
            affs.append({"affordance_id": aff_id, "mask": rec})
    return {
        "obj_id": lab.obj_id,
        "obj_name": lab.obj_name,
        "T_cam_obj": pose_list(lab.T_cam_obj),
        "px_count_all": lab.px_all if known else lab.px,
        "px_count_visib": lab.px,
        "visib_fract": lab.visib_fract if known else None,
        "bbox_obj": lab.amodal.mask.bbox if lab.amodal is not None else lab.mask.bbox,
        "bbox_visib": lab.mask.bbox,
        "mask": mask_record(lab.mask, fmt),
        "parts": parts,
        "affordances": affs,
    }


def frame_record(index: int, scene_id: int, im_id: int, K: np.ndarray, width: int, height: int,
                 files: dict[str, str], labels: Sequence[InstanceLabel], depth_scale: float,
                 fmt: MaskFormat) -> FrameRecord:
    return {
        "index": index,
        "scene_id": scene_id,
        "im_id": im_id,
        "width": width,
        "height": height,
        "files": files,
        "cam_K": [float(x) for x in np.asarray(K).reshape(9)],
        "depth_scale": depth_scale,
        "instances": [instance_record(lab, fmt) for lab in labels],
    }
