"""Per-item records: what a worker hands to the merge step (JSON-serialisable, no ids yet).

A record describes one image: its files, camera and every instance with its parts. Global
COCO ids are assigned only when records are merged, in item order, so the result does not
depend on which worker produced which item.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from datagen.io.masks import encode_rle_box
from datagen.labels.instances import InstanceLabel


def pose_list(T: np.ndarray) -> list[list[float]]:
    return [[float(x) for x in row] for row in np.asarray(T)]


def _rle(mask: np.ndarray, bbox: list[int] | None) -> dict:
    """RLE of a mask whose tight box is known (only that box is scanned)."""
    h, w = mask.shape
    if bbox is None or bbox[2] <= 0:
        return encode_rle_box(np.zeros((0, 0), bool), 0, 0, h, w)
    x, y, bw, bh = bbox
    return encode_rle_box(mask[y:y + bh, x:x + bw], x, y, h, w)


def instance_record(lab: InstanceLabel) -> dict:
    known = lab.amodal is not None
    return {
        "obj_id": lab.obj_id,
        "obj_name": lab.obj_name,
        "T_cam_obj": pose_list(lab.T_cam_obj),
        "px_count_all": lab.px_all if known else lab.px,
        "px_count_visib": lab.px,
        "visib_fract": lab.visib_fract if known else None,
        "bbox_obj": lab.amodal.bbox if lab.amodal is not None else lab.bbox,
        "bbox_visib": lab.bbox,
        "mask": _rle(lab.mask, lab.bbox),
        "parts": [
            {
                "part_id": p.part_id,
                "part_name": p.part_name,
                "affordance_id": p.affordance_id,
                "T_cam_part": pose_list(p.T_cam_part),
                "px_count_all": p.px_count_all,
                "px_count_visib": p.px,
                "visib_fract": p.visib_fract if known else None,
                "mask": _rle(p.mask, p.bbox),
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
