"""The room (PR), or the support alone (DR), a rendered scene stands in: static boxes that
occlude but are no instances; their look is chosen per scene (datagen.scene.looks).

With `furniture`, a table gets legs and the room what real tabletop captures show around
the table: a wall close behind it, cabinets, open shelves with boxes on their boards,
side tables and cardboard boxes on the floor, at 5-80 cm from the table's edge."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datagen.geometry.se3 import make_T, rot_z
from datagen.scene.looks import EnvBox
from datagen.scene.physics import Support

FURNITURE = ("cabinet", "shelf", "side_table", "boxes")


def _piece(kind: str, rng: np.random.Generator, floor_z: float, top_z: float
           ) -> tuple[list[tuple[tuple[float, float, float], np.ndarray, str]], float, float]:
    """The boxes of one piece of furniture in its own frame (x along its front, y its
    depth, front face at y = 0, towards -y; z world) and its width and depth."""
    boxes: list[tuple[tuple[float, float, float], np.ndarray, str]] = []

    def box(w: float, d: float, h: float, x: float, y: float, z: float, role: str) -> None:
        boxes.append(((w / 2, d / 2, h / 2), np.array([x, y, z]), role))

    if kind == "cabinet":
        w, d, h = rng.uniform(0.4, 1.0), rng.uniform(0.3, 0.6), rng.uniform(0.5, 1.3)
        box(w, d, h, 0, d / 2, floor_z + h / 2, "furniture")
    elif kind == "shelf":
        w, d, h = rng.uniform(0.6, 1.2), rng.uniform(0.25, 0.4), rng.uniform(0.8, 2.0)
        t = 0.02
        box(t, d, h, -w / 2 + t / 2, d / 2, floor_z + h / 2, "furniture")
        box(t, d, h, w / 2 - t / 2, d / 2, floor_z + h / 2, "furniture")
        box(w, t, h, 0, d - t / 2, floor_z + h / 2, "furniture")
        boards = int(rng.integers(3, 6))
        for k in range(boards):
            z = floor_z + 0.05 + k * (h - 0.07) / (boards - 1)
            box(w - 2 * t, d - t, t, 0, (d - t) / 2, z, "furniture")
            if k < boards - 1:  # things on the board
                for _ in range(int(rng.integers(0, 4))):
                    bw, bd = rng.uniform(0.05, 0.25), rng.uniform(0.1, d - t)
                    bh = min(rng.uniform(0.05, 0.3), (h - 0.07) / (boards - 1) - 0.03)
                    bx = rng.uniform(-w / 2 + t + bw / 2, w / 2 - t - bw / 2)
                    box(bw, bd, bh, bx, d - t - bd / 2, z + t / 2 + bh / 2, "box")
    elif kind == "side_table":
        w, d = rng.uniform(0.4, 0.9), rng.uniform(0.4, 0.7)
        z_top = top_z + rng.uniform(-0.3, 0.05)
        box(w, d, 0.03, 0, d / 2, z_top - 0.015, "furniture")
        for sx in (-1, 1):
            for sy in (0, 1):
                box(0.04, 0.04, z_top - 0.03 - floor_z, sx * (w / 2 - 0.04),
                    0.04 + sy * (d - 0.08), (z_top - 0.03 + floor_z) / 2, "furniture")
    else:  # cardboard boxes on the floor, some stacked
        w, d = rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.5)
        z = floor_z
        for _ in range(int(rng.integers(1, 4))):
            bw, bd, bh = w * rng.uniform(0.6, 1.0), d * rng.uniform(0.6, 1.0), \
                rng.uniform(0.15, 0.45)
            box(bw, bd, bh, rng.uniform(-(w - bw) / 2, (w - bw) / 2 + 1e-9), d / 2, z + bh / 2,
                "box")
            z += bh
    return boxes, float(w), float(d)


def furniture_boxes(table: np.ndarray, floor_z: float, room: np.ndarray,
                    rng: np.random.Generator) -> list[EnvBox]:
    """2-5 pieces of furniture standing around a table (rectangle x0, y0, x1, y1), each
    facing it from one of its sides, 5-80 cm from its edge, inside the room (rectangle),
    none overlapping."""
    out: list[EnvBox] = []
    placed: list[np.ndarray] = []  # footprints as (xmin, ymin, xmax, ymax)
    for _ in range(int(rng.integers(2, 6))):
        kind = FURNITURE[int(rng.integers(len(FURNITURE)))]
        boxes, w, d = _piece(kind, rng, floor_z, 0.0)
        for _try in range(6):
            side = int(rng.integers(4))  # +x, -x, +y, -y of the table
            yaw = (-np.pi / 2, np.pi / 2, 0.0, np.pi)[side] + rng.uniform(-0.15, 0.15)
            gap = rng.uniform(0.05, 0.8)
            ax = 0 if side < 2 else 1
            pos = rng.uniform(table[1 - ax] - 0.3, table[3 - ax] + 0.3)
            edge = table[2 + ax] + gap if side % 2 == 0 else table[ax] - gap
            centre = (edge, pos) if ax == 0 else (pos, edge)
            R = rot_z(yaw)
            corners = np.array([[x, y, 0] for x in (-w / 2, w / 2) for y in (0, d)]) @ R.T
            fp = np.array([*(corners[:, :2].min(0) + centre), *(corners[:, :2].max(0) + centre)])
            inside = np.all(fp[:2] > room[:2] + 0.05) and np.all(fp[2:] < room[2:] - 0.05)
            clear = all(fp[0] >= q[2] or fp[2] <= q[0] or fp[1] >= q[3] or fp[3] <= q[1]
                        for q in [*placed, table])
            if inside and clear:
                placed.append(fp)
                T = make_T(R, np.array([*centre, 0.0]))
                out += [EnvBox(half, T @ make_T(np.eye(3), c), role) for half, c, role in boxes]
                break
    return out


@dataclass
class Room:
    """What a scene stands in, drawn once per scene (stream "room"): the table top
    (rectangle x0, y0, x1, y1 in the support frame, thickness), the floor height, the room
    (rectangle) and its height, and the furniture's boxes. Physics drops onto this table."""

    table: np.ndarray
    thick: float
    floor_z: float
    room: np.ndarray
    height: float
    furniture: list[EnvBox]
    legs: bool


def draw_room(support: Support, rng: np.random.Generator | None, furniture: bool) -> Room:
    """Without `rng` the room of earlier versions; with it, one made for the scene: the
    table top 10-50 cm wider than the drop area on each side and 2-5 cm thick, the floor
    70-80 cm below it, a room 3.6-7 m across with walls 2.4-3 m high. With `furniture`
    (needs `rng`): each side of the table 3-60 cm beyond the drop area (objects near an
    edge, the floor in view), the top 8-80 cm above the floor (a desk or a board on the
    floor), legs, a room 2.4-5 m across with one wall 0.3-1.5 m from the table, and
    `furniture_boxes` (a bin stands on such a table)."""
    sx, sy = support.size
    m = 0.15
    table = np.array([-sx / 2 - m, -sy / 2 - m, sx / 2 + m, sy / 2 + m])
    thick, floor_z, half, height = 0.04, -0.75, 2.5, 2.8
    if rng is not None:
        if support.kind == "table":
            ex, ey = rng.uniform(0.1, 0.5, 2)
            thick = float(rng.uniform(0.02, 0.05))
            table = np.array([-sx / 2 - ex, -sy / 2 - ey, sx / 2 + ex, sy / 2 + ey])
        floor_z = -float(rng.uniform(0.7, 0.8))
        half = float(rng.uniform(1.8, 3.5))
        height = float(rng.uniform(2.4, 3.0))
    room = np.array([-half, -half, half, half])
    boxes: list[EnvBox] = []
    if furniture and rng is not None:
        e = rng.uniform(0.03, 0.6, 4)
        if support.kind == "bin":
            e += support.wall + 0.05
        table = np.array([-sx / 2 - e[0], -sy / 2 - e[1], sx / 2 + e[2], sy / 2 + e[3]])
        floor_z = -float(rng.uniform(0.08, 0.8))
        half = float(rng.uniform(1.2, 2.5))
        axis, side = int(rng.integers(2)), int(rng.integers(2))
        gap = float(rng.uniform(0.3, 1.5))  # table edge to the near wall
        shift = table[2 + axis] + gap - half if side else table[axis] - gap + half
        room = np.array([-half, -half, half, half])
        room[[axis, axis + 2]] += shift
        boxes = furniture_boxes(table, floor_z, room, rng)
    return Room(table, thick, floor_z, room, height, boxes, furniture and rng is not None)


def environment_boxes(support: Support, pr: bool, room: Room | None = None) -> list[EnvBox]:
    """The support's boxes; for PR also a floor and four walls around it; with a drawn
    `room` its table, legs and furniture (DR: no floor and walls; its background shows
    behind, and a floor could not hide anything a pair's PR twin shows)."""
    boxes = [EnvBox((float(half[0]), float(half[1]), float(half[2])),
                    make_T(np.eye(3), centre), "support") for half, centre in support.boxes()]
    if not pr and (room is None or not room.legs):
        return boxes
    r = room or draw_room(support, None, False)
    x0, y0, x1, y1 = r.table
    mid = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    top = -r.thick
    role = "support"
    if support.kind == "table" and room is not None:
        boxes = [EnvBox(((x1 - x0) / 2, (y1 - y0) / 2, r.thick / 2),
                        make_T(np.eye(3), np.array([*mid, -r.thick / 2])), "support")]
    elif r.legs:  # a bin on a table
        top, role = -support.wall - 0.03, "furniture"
        boxes.append(EnvBox(((x1 - x0) / 2, (y1 - y0) / 2, 0.015),
                            make_T(np.eye(3), np.array([*mid, top + 0.015])), role))
    if r.legs:
        leg, inset = 0.05, 0.05
        h = top - r.floor_z
        for x in (x0 + inset + leg / 2, x1 - inset - leg / 2):
            for y in (y0 + inset + leg / 2, y1 - inset - leg / 2):
                boxes.append(EnvBox((leg / 2, leg / 2, h / 2), make_T(np.eye(3), np.array(
                    [x, y, r.floor_z + h / 2])), role))
        boxes += r.furniture
    if not pr:
        return boxes
    rx0, ry0, rx1, ry1 = r.room
    c = np.array([(rx0 + rx1) / 2, (ry0 + ry1) / 2])
    hx, hy = (rx1 - rx0) / 2, (ry1 - ry0) / 2
    boxes.append(EnvBox((hx, hy, 0.01), make_T(np.eye(3), np.array([*c, r.floor_z - 0.01])),
                        "floor"))
    h2 = r.height / 2
    for x, y, wx, wy in ((hx, 0, 0.01, hy), (-hx, 0, 0.01, hy), (0, hy, hx, 0.01),
                         (0, -hy, hx, 0.01)):
        boxes.append(EnvBox((wx, wy, h2), make_T(np.eye(3), np.array(
            [c[0] + x, c[1] + y, r.floor_z + h2])), "wall"))
    return boxes
