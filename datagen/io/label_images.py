"""datagen's per-frame label images: part labels (uint16) and affordance labels (uint8)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from datagen.io.images import write_png
from datagen.labels.instances import InstanceLabel

#: part_label value = PART_LABEL_STRIDE * (gt index + 1) + part id (so up to 64 instances
#: and 999 parts per object fit in uint16; 0 = background).
PART_LABEL_STRIDE = 1000


def label_images(labels: Sequence[InstanceLabel],
                 shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(part_label uint16, affordance_label uint8) of one frame; 0 = background."""
    part_img = np.zeros(shape, np.uint16)
    aff_img = np.zeros(shape, np.uint8)
    for gt, lab in enumerate(labels):
        for p in lab.parts:
            p.mask.paint(part_img, PART_LABEL_STRIDE * (gt + 1) + p.part_id)
            p.mask.paint(aff_img, p.affordance_id)
    return part_img, aff_img


def write_label_images(root: Path, labels: Sequence[InstanceLabel], shape: tuple[int, int],
                       files: dict[str, str], png: Callable = write_png
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Write the part and affordance label images (paths `files[role]` under `root`);
    return them."""
    part_img, aff_img = label_images(labels, shape)
    png(Path(root) / files["part_label"], part_img)
    png(Path(root) / files["affordance_label"], aff_img)
    return part_img, aff_img
