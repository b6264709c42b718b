"""Per-item records: what a worker hands to the merge step (JSON-serialisable, no ids yet).

A record describes one image: its files, camera and every instance with its parts. Global
COCO ids are assigned only when records are merged, in item order, so the result does not
depend on which worker produced which item.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from datagen.io.masks import bbox_xywh, encode_rle
from datagen.labels.instances import InstanceLabel


def pose_list(T: np.ndarray) -> list[list[float]]:
    return [[float(x) for x in row] for row in np.asarray(T)]


def instance_record(lab: InstanceLabel) -> dict:
    amodal = lab.amodal if lab.amodal is not None else lab.mask
    return {
        "obj_id": lab.obj_id,
        "obj_name": lab.obj_name,
        "T_cam_obj": pose_list(lab.T_cam_obj),
        "px_count_all": int(amodal.sum()),
        "px_count_visib": int(lab.mask.sum()),
        "visib_fract": lab.visib_fract if lab.amodal is not None else None,
        "bbox_obj": bbox_xywh(amodal),
        "bbox_visib": bbox_xywh(lab.mask),
        "mask": encode_rle(lab.mask),
        "parts": [
            {
                "part_id": p.part_id,
                "part_name": p.part_name,
                "affordance_id": p.affordance_id,
                "T_cam_part": pose_list(p.T_cam_part),
                "px_count_all": p.px_count_all,
                "px_count_visib": int(p.mask.sum()),
                "visib_fract": p.visib_fract if lab.amodal is not None else None,
                "mask": encode_rle(p.mask),
            }
            for p in lab.parts
        ],
    }


def frame_record(index: int, scene_id: int, im_id: int, K: np.ndarray, width: int, height: int,
                 files: dict[str, str], labels: Sequence[InstanceLabel],
                 depth_scale: float, extra: dict | None = None) -> dict:
    """`files` maps roles ("rgb", "depth", ...) to paths relative to the dataset root."""
    return {
        "index": index,
        "scene_id": scene_id,
        "im_id": im_id,
        "width": width,
        "height": height,
        "files": files,
        "cam_K": [float(x) for x in np.asarray(K).reshape(9)],
        "depth_scale": depth_scale,
        "instances": [instance_record(lab) for lab in labels],
        **(extra or {}),
    }
