"""The room (PR) or the support alone (DR) a rendered scene stands in: static boxes that
occlude but are no instances. pybullet gets them as plain boxes (they shape the depth and
occlude the labels), built once per worker and parked between scenes; their look is the
shading scene's (datagen.scene.looks), chosen per scene."""

from __future__ import annotations

import numpy as np

from datagen.geometry.se3 import make_T
from datagen.render.pybullet_backend import Renderer
from datagen.scene.looks import EnvBox
from datagen.scene.physics import Support

FLOOR_Z = -0.75  # the floor below the table top (m)
ROOM_HALF = 2.5  # half the room's width (m)


def environment_boxes(support: Support, pr: bool) -> list[EnvBox]:
    """The support's boxes, and for PR a floor and four walls around it."""
    boxes = [EnvBox((float(half[0]), float(half[1]), float(half[2])),
                    make_T(np.eye(3), centre), "support") for half, centre in support.boxes()]
    if not pr:
        return boxes
    half = ROOM_HALF
    boxes.append(EnvBox((half, half, 0.01), make_T(np.eye(3), np.array([0, 0, FLOOR_Z - 0.01])),
                        "floor"))
    for x, y, hx, hy in ((half, 0, 0.01, half), (-half, 0, 0.01, half),
                         (0, half, half, 0.01), (0, -half, half, 0.01)):
        boxes.append(EnvBox((hx, hy, 1.4), make_T(np.eye(3), np.array([x, y, FLOOR_Z + 1.4])),
                            "wall"))
    return boxes


class Environments:
    """The pybullet bodies of the PR room and the DR support: each built once per worker
    and parked (moved out of sight) while the other is drawn."""

    def __init__(self, renderer: Renderer, support: Support) -> None:
        self.r, self.support = renderer, support
        self.built: dict[bool, list[tuple[int, np.ndarray]]] = {}  # pr -> (uid, T_world)
        self.shown: bool | None = None

    def show(self, pr: bool) -> list[EnvBox]:
        """Put this style's environment in place (parking the other); its boxes."""
        boxes = environment_boxes(self.support, pr)
        if self.shown is not None and self.shown != pr:
            for uid, _ in self.built[self.shown]:
                self.r.set_pose(uid, None)
        if pr not in self.built:
            self.built[pr] = [(self.r.add_box(b.half, b.T_world), b.T_world) for b in boxes]
        elif self.shown != pr:
            for uid, T in self.built[pr]:
                self.r.set_pose(uid, T)
        self.shown = pr
        return boxes
