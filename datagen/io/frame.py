"""The frame path every labelling job shares: labels -> files -> record.

A job renders (or reads) a frame and computes its `InstanceLabel`s; `write_frame` writes the
frame's images (RGB, depth, part and affordance label images), whatever the selected formats
write per frame (BOP masks), and returns the frame's typed record for the merge.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datagen.geometry.camera import Camera
from datagen.io.formats import Format, FrameLabels
from datagen.io.images import BackgroundWriter, depth_png
from datagen.io.label_images import write_label_images
from datagen.labels.instances import InstanceLabel
from datagen.labels.records import FrameRecord, MaskFormat, frame_record, visib_record
from datagen.masks import CropMask


@dataclass
class Frame:
    """One labelled image, ready to be written. `files` maps roles (rgb, depth, part_label,
    affordance_label, ...) to paths relative to the output root; `rgb` and `depth` are
    written when given (parts-from-poses leaves the dataset's own images in place)."""

    index: int
    scene_id: int
    im_id: int
    cam: Camera
    labels: list[InstanceLabel]
    files: dict[str, str]
    split: str = ""
    rgb: np.ndarray | None = None  # (H, W, 3) uint8 RGB
    depth: np.ndarray | None = None  # (H, W) metres, 0 = no measurement
    depth_scale: float = 1.0  # BOP: depth in mm = png value x depth_scale
    #: BOP's visible masks by its depth rule (render --bop-visib-delta), one per label
    bop_visib: list[CropMask] | None = None


def write_frame(root: Path, frame: Frame, formats: Sequence[Format], mask_format: MaskFormat,
                writer: BackgroundWriter) -> FrameRecord:
    """Submit every file of `frame` to `writer` (call `writer.wait()` before the item's done
    record) and return its record."""
    root = Path(root)
    f = frame.files
    if frame.rgb is not None:
        bgr = frame.rgb[..., ::-1]
        (writer.jpg if f["rgb"].endswith(".jpg") else writer.png)(root / f["rgb"], bgr)
    stored_depth = None
    if frame.depth is not None:
        stored_depth = depth_png(frame.depth, frame.depth_scale)
        writer.png(root / f["depth"], stored_depth)
    shape = (frame.cam.height, frame.cam.width)
    write_label_images(root, frame.labels, shape, f, writer.png)
    for fmt in formats:
        if fmt.frame is not None:
            fmt.frame(root, FrameLabels(frame.split, frame.scene_id, frame.im_id, frame.labels,
                                        frame.bop_visib), writer.png)
    rec = frame_record(frame.index, frame.scene_id, frame.im_id, frame.cam.K, frame.cam.width,
                       frame.cam.height, f, frame.labels, frame.depth_scale, mask_format)
    for k, (inst, lab) in enumerate(zip(rec["instances"], frame.labels, strict=True)):
        if stored_depth is not None and lab.amodal is not None:  # BOP's px_count_valid
            inst["px_count_valid"] = lab.amodal.mask.count_in(stored_depth > 0)
        if frame.bop_visib is not None:
            inst["bop_visib"] = visib_record(frame.bop_visib[k], lab)
    return rec
