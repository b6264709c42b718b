"""The room (PR) or the support alone (DR) a rendered scene stands in: static boxes that
occlude but are no instances; their look is chosen per scene (datagen.scene.looks)."""

from __future__ import annotations

import numpy as np

from datagen.geometry.se3 import make_T
from datagen.scene.looks import EnvBox
from datagen.scene.physics import Support


def environment_boxes(support: Support, pr: bool,
                      rng: np.random.Generator | None = None) -> list[EnvBox]:
    """The support's boxes; for PR also a floor and four walls around it. With `rng`, a
    room made for the scene: the table top 10-50 cm wider than the drop area on each side
    and 2-5 cm thick (drawn only: physics keeps the support), the floor 70-80 cm below it,
    a room 3.6-7 m across with walls 2.4-3 m high; without, the room of earlier versions."""
    boxes = [EnvBox((float(half[0]), float(half[1]), float(half[2])),
                    make_T(np.eye(3), centre), "support") for half, centre in support.boxes()]
    if not pr:
        return boxes
    floor_z, half, height = -0.75, 2.5, 2.8
    if rng is not None:
        if support.kind == "table":
            sx, sy = support.size
            ex, ey = rng.uniform(0.1, 0.5, 2)
            thick = float(rng.uniform(0.02, 0.05))
            boxes = [EnvBox((float(sx / 2 + ex), float(sy / 2 + ey), thick / 2),
                            make_T(np.eye(3), np.array([0, 0, -thick / 2])), "support")]
        floor_z = -float(rng.uniform(0.7, 0.8))
        half = float(rng.uniform(1.8, 3.5))
        height = float(rng.uniform(2.4, 3.0))
    boxes.append(EnvBox((half, half, 0.01), make_T(np.eye(3), np.array([0, 0, floor_z - 0.01])),
                        "floor"))
    h2 = height / 2
    for x, y, hx, hy in ((half, 0, 0.01, half), (-half, 0, 0.01, half),
                         (0, half, half, 0.01), (0, -half, half, 0.01)):
        boxes.append(EnvBox((hx, hy, h2), make_T(np.eye(3), np.array([x, y, floor_z + h2])),
                            "wall"))
    return boxes
