"""Lights for the pybullet renderer, and the 8-bit <-> linear-light tables used to apply a
light's colour and intensity after rendering."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Light:
    """pybullet's single directional light (direction points from the scene to the light).

    TinyRenderer honours every field. The EGL plugin honours only `direction` (measured:
    colour, distance, the three coefficients and the shadow flag change no pixel), so
    `Renderer` applies `color` itself there, in linear light after rendering; `intensity`
    scales the rendered colour (linear light) with both renderers.
    """

    direction: tuple[float, float, float] = (0.3, -0.5, 1.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    distance: float = 2.0
    ambient: float = 0.6
    diffuse: float = 0.5
    specular: float = 0.1
    shadow: bool = False
    intensity: float = 1.0


GAMMA = 2.2  # 8-bit render values are treated as gamma-2.2 encoded
TO_LINEAR = ((np.arange(256) / 255.0) ** GAMMA).astype(np.float32)
#: linear -> 8 bit, indexed by sqrt(linear) * 4095 (fine steps near black as well)
_FROM_SQRT_LINEAR = np.round((np.arange(4096) / 4095.0) ** (2 / GAMMA) * 255).astype(np.uint8)


def from_linear(lin: np.ndarray) -> np.ndarray:
    """8-bit values of linear-light values (clipped to [0, 1])."""
    idx = (np.sqrt(np.clip(lin, 0.0, 1.0)) * 4095 + 0.5).astype(np.int32)
    return _FROM_SQRT_LINEAR[idx]
