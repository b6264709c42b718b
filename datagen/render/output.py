"""What a renderer (or the ray-cast labeler) returns for one view: its own module, so that
labelling code does not import pybullet."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class RenderOutput:
    """One render. Pixel (v, u) = row v, column u; OpenCV camera frame."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 z-depth in metres, 0 where nothing was drawn
    instance: np.ndarray  # (H, W) uint8 (int32 past 254): instance index + 1, 0 = background
    part: np.ndarray  # (H, W) uint8 (or int32): part index + 1 within that instance, 0 = none
