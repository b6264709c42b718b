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
from datagen.masks import EMPTY_XYWH, Box, CropMask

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


class VisibRecord(TypedDict):
    px_count_visib: int
    visib_fract: float
    bbox_obj: list[int]
    bbox_visib: list[int]


class InstanceRecord(TypedDict):
    obj_id: int
    obj_name: str
    T_cam_obj: Matrix
    px_count_all: int
    px_count_visib: int
    visib_fract: float | None
    #: BOP's [x, y, w, h], w = x_max - x_min (bop_toolkit misc.calc_2d_bbox), of the whole
    #: silhouette (may extend beyond the image); [-1]*4 when empty
    bbox_obj: list[int]
    bbox_visib: list[int]
    px_count_valid: int  # in-image silhouette pixels with a depth measurement (BOP)
    #: scene_gt_info's visibility by BOP's depth rule (render --bop-visib-delta)
    bop_visib: NotRequired[VisibRecord]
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
    surfaces: NotRequired[dict]  # render: what the support, floor and walls are made of
    sensor: NotRequired[dict]  # render --sensor-effects: the augmentations drawn
    pair_im_id: NotRequired[int]  # render --preset pair: the twin view's im_id
    frame: NotRequired[str]  # parts-from-poses: the dataset's frame key
    depth_test: NotRequired[dict | None]
    dataset_mask_iou: NotRequired[list[float]]
    models: NotRequired[dict[str, dict]]
    #: render --renderer cycles: share of pixels (off object edges) where Cycles' object-
    #: index pass agrees with the ray-cast masks
    cycles_index_agreement: NotRequired[float]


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
    clutter: list[str]  # unlabelled pieces on the table
    floor_clutter: list[str]  # and on the floor
    physics: dict[str, float]
    T_world_objs: list[Matrix]
    placement: str  # drop, upright or mixed (render's `placement` for this scene)
    rest: list[dict]  # per object: resting state (datagen.scene.placement.resting_state)
    views: list[FrameRecord]


def bop_box(box: Box | None) -> list[int]:
    """A box (datagen.masks convention) as BOP writes it: [x_min, y_min, x_max - x_min,
    y_max - y_min] over the pixel indices (bop_toolkit's misc.calc_2d_bbox); [-1]*4 for
    none."""
    if box is None:
        return list(EMPTY_XYWH)
    x0, y0, x1, y1 = box
    return [x0, y0, x1 - 1 - x0, y1 - 1 - y0]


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


def visib_record(seen: CropMask, lab: InstanceLabel) -> VisibRecord:
    """scene_gt_info's visibility fields for a visible mask `seen` of instance `lab`."""
    n_all = lab.px_all if lab.amodal is not None else lab.px
    shown = seen.area > 0
    whole = (lab.amodal.box_all or lab.amodal.mask.tight().box) if lab.amodal is not None \
        and lab.amodal.px else seen.tight().box if shown else None
    return {"px_count_visib": seen.area,
            "visib_fract": float(seen.area / n_all) if n_all > 0 else 0.0,
            "bbox_obj": bop_box(whole if shown else None),
            "bbox_visib": bop_box(seen.tight().box if shown else None)}


def instance_record(lab: InstanceLabel, fmt: MaskFormat) -> InstanceRecord:
    known = lab.amodal is not None
    seen = visib_record(lab.mask, lab)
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
        # as bop_toolkit's calc_gt_info: no box for an instance with no visible pixel
        "bbox_obj": seen["bbox_obj"],
        "bbox_visib": seen["bbox_visib"],
        "px_count_valid": lab.amodal.mask.area if lab.amodal is not None else lab.px,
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
