"""YCB-Video extension files that parts-from-poses writes next to each frame: the part poses
(`-parts.json`) and, with --ycbv-compat, the files DenseFusion-style part-pose loaders read
(`-obj_part_label.png`, `-aff_label.png` and the meta with part fields). docs/formats.md."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from datagen.errors import InputError
from datagen.io.images import write_png
from datagen.io.readers import FrameData
from datagen.labels.instances import InstanceLabel
from datagen.labels.records import pose_list
from datagen.masks import EMPTY_XYWH
from datagen.paths import atomic_write_bytes
from datagen.specs.load import ObjectModel


def part_poses(fr: FrameData, labels: Sequence[InstanceLabel], models: Sequence[ObjectModel],
               obj_part_ids: dict[tuple[int, int], int], depth_report: dict | None) -> dict:
    """The content of `-parts.json`: every instance and every part, visible or not."""
    objects = []
    for k, (lab, m) in enumerate(zip(labels, models, strict=True)):
        parts = []
        for p, part in zip(lab.parts, m.parts, strict=True):
            parts.append({"part_id": p.part_id, "part_name": p.part_name,
                          "affordance_id": p.affordance_id,
                          "obj_part_id": obj_part_ids.get((lab.obj_id, p.part_id)),
                          "T_cam_part": pose_list(p.T_cam_part),
                          "T_obj_part": pose_list(part.T_obj_part),
                          "px_count_visib": p.px, "px_count_all": p.px_count_all,
                          "visib_fract": p.visib_fract, "bbox_visib": p.mask.bbox})
        objects.append({"instance_id": k, "cls_index": fr.meta["cls_indexes"][k],
                        "obj_name": lab.obj_name, "obj_id": lab.obj_id,
                        "T_cam_obj": pose_list(lab.T_cam_obj), "visib_fract": lab.visib_fract,
                        "parts": parts})
    return {"frame": fr.ref.key, "units": "metres; 4x4 transforms, OpenCV camera frame",
            "objects": objects, "depth_test": depth_report}


def write_compat(root: Path, files: dict[str, str], fr: FrameData,
                 labels: Sequence[InstanceLabel], obj_part_ids: dict[tuple[int, int], int],
                 aff_img: np.ndarray) -> None:
    """The --ycbv-compat files of one frame. The .mat has no timestamp (reruns are
    byte-identical)."""
    from scipy.io import savemat

    op_img = np.zeros((fr.height, fr.width), np.uint8)
    meta = {k: v for k, v in fr.meta["mat"].items() if not k.startswith("__")}
    ids = []
    for lab in labels:
        for p in lab.parts:
            opid = obj_part_ids[(lab.obj_id, p.part_id)]
            if opid > 255:
                raise InputError(f"object-part id {opid} does not fit the uint8 "
                                 "-obj_part_label.png of --ycbv-compat")
            p.mask.paint(op_img, opid)
            ids.append(opid)
            tag = f"{opid:03d}"
            meta[f"obj_part_rotation_{tag}"] = p.T_cam_part[:3, :3]
            meta[f"obj_part_translation_{tag}"] = p.T_cam_part[:3, 3]
            x, y, bw, bh = p.mask.bbox
            box = list(EMPTY_XYWH) if bw <= 0 else [x, y, x + bw, y + bh]
            meta[f"obj_part_bbox_{tag}"] = np.array(box, dtype=np.int64)
            meta[f"obj_part_visib_fract_{tag}"] = np.float64(p.visib_fract)
    meta["obj_part_ids"] = np.array(ids, dtype=np.int64)
    meta["aff_ids"] = np.unique(aff_img[aff_img > 0]).astype(np.int64)
    write_png(root / files["compat_obj_part_label"], op_img)
    write_png(root / files["compat_aff_label"], aff_img)
    buf = io.BytesIO()
    savemat(buf, meta, do_compression=True)
    atomic_write_bytes(root / files["compat_meta"], mat_without_timestamp(buf.getvalue()))


#: the 116-byte text at the start of a MAT 5 file; scipy writes its creation time there
MAT_HEADER = b"MATLAB 5.0 MAT-file, written by datagen".ljust(116, b" ")


def mat_without_timestamp(data: bytes) -> bytes:
    """A MAT 5 file with a fixed descriptive header (reruns give identical bytes)."""
    return MAT_HEADER + data[116:]
