"""Drop objects onto a support surface with pybullet physics, until they are at rest.

Collision shapes come from a convex decomposition of each mesh, cached on disk: meshes
whose connected components are each convex (the shipped procedural meshes) are split into
those components' hulls; other meshes go through pybullet's V-HACD. Each piece is one
object ("o") in a cached OBJ, which pybullet turns into a compound of convex hulls.

The physics client is separate from the renderer's client: the drop gives poses, the
renderer draws the visual bodies at those poses.
"""

from __future__ import annotations

import logging
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from datagen.geometry.se3 import (
    R_from_quat_xyzw,
    make_T,
    quat_xyzw_from_R,
    random_rotation,
    rot_z,
)
from datagen.paths import cache_dir
from datagen.render.bullet import BulletClient, quiet_fds
from datagen.specs.load import ObjectModel

log = logging.getLogger(__name__)

#: a component counts as convex when its volume is at least this fraction of its hull's
CONVEX_FILL = 0.97
TIME_STEP = 1.0 / 240.0
REST_STEPS = 30  # at rest: over the last 30 steps (1/8 s) no object moved more than
REST_MOTION = 0.0005  # this many metres
REST_TURN_DEG = 0.2  # nor turned more than this
CHECK_EVERY = 5  # steps between pose snapshots
PENETRATION_TOL = 0.004  # m: deeper contacts mean interpenetration
ROLLING_FRICTION = 0.01
MARGIN = 0.00005  # m: collision margin (pybullet: 1 mm): resting gaps 0.05 mm per body


def convex_pieces(mesh: trimesh.Trimesh) -> list[trimesh.Trimesh] | None:
    """Hulls of the connected components if every component is convex, else None. The
    geometry alone is split: trimesh copies a mesh's visual into every piece, and a baked
    texture (2048² px) times the hundreds of charts of a UV atlas filled the memory."""
    parts = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).split(
        only_watertight=False)
    hulls = []
    for c in parts:
        try:
            hull = c.convex_hull
        except Exception:  # noqa: BLE001 - flat or degenerate component
            return None
        if not c.is_watertight or hull.volume <= 0 or abs(c.volume) < CONVEX_FILL * hull.volume:
            return None
        hulls.append(hull)
    return hulls or None


def collision_file(model: ObjectModel) -> Path:
    """OBJ with one convex piece per object, cached by the model's digest."""
    path = cache_dir() / "collision" / f"{model.name}-{model.digest}.obj"
    if path.exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    pieces = convex_pieces(model.mesh)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".obj")
    os.close(fd)
    if pieces is not None:
        lines, base = [], 1
        for k, h in enumerate(pieces):
            lines.append(f"o piece{k}")
            lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in h.vertices]
            lines += [f"f {a + base} {b + base} {c + base}" for a, b, c in h.faces]
            base += len(h.vertices)
        Path(tmp).write_text("\n".join(lines) + "\n")
        method = f"{len(pieces)} convex components"
    else:
        src = Path(tmp).with_suffix(".in.obj")
        trimesh.Trimesh(model.mesh.vertices, model.mesh.faces, process=False).export(str(src))
        bc = BulletClient()
        with quiet_fds():
            bc.vhacd(str(src), tmp, str(Path(tmp).with_suffix(".log")), resolution=200000)
        bc.close()
        src.unlink(missing_ok=True)
        Path(tmp).with_suffix(".log").unlink(missing_ok=True)
        method = "V-HACD"
    os.replace(tmp, path)
    log.debug("collision shape of %s: %s (cached in %s)", model.name, method, path.parent)
    return path


def centre_of_mass(model: ObjectModel) -> np.ndarray:
    """Where physics puts the object's centre of mass: the solid's for a closed mesh, else
    the centre of its bounds (a scan with holes has no volume to integrate)."""
    return np.asarray(model.mesh.center_mass if model.mesh.is_watertight
                      else model.mesh.bounds.mean(axis=0), np.float64)


def _motion(before: list[tuple], after: list[tuple]) -> tuple[float, float]:
    """Largest (translation m, rotation deg) of any body between two snapshots of
    (position, quaternion)."""
    move = max(float(np.linalg.norm(np.subtract(a[0], b[0]))) for a, b in zip(before, after,
                                                                              strict=True))
    turn = max(float(np.degrees(2 * np.arccos(np.clip(abs(np.dot(a[1], b[1])), 0.0, 1.0))))
               for a, b in zip(before, after, strict=True))
    return move, turn


#: clutter set at the table's edge, facing its middle (a monitor on a desk), and how deep
#: that edge band is (m); placement.place_clutter sets it there, and a drop stands it there
AT_EDGE = {"clutter_monitor": 0.2}
#: the yaw that turns a piece's front (mesh -y) to the middle from edge +y, -y, +x, -x
EDGE_YAW = (0.0, np.pi, -np.pi / 2, np.pi / 2)


def edge_band(area: np.ndarray, side: int, depth: float) -> np.ndarray:
    """The band `depth` deep along edge `side` (+y, -y, +x, -x) of `area` (x0, y0, x1, y1)."""
    band = area.copy()
    if side == 0:
        band[1] = max(area[1], area[3] - depth)
    elif side == 1:
        band[3] = min(area[3], area[1] + depth)
    elif side == 2:
        band[0] = max(area[0], area[2] - depth)
    else:
        band[2] = min(area[2], area[0] + depth)
    return band


@dataclass
class Support:
    """What objects are dropped on: a table top (z = 0 is its surface) or a bin."""

    kind: str = "table"  # "table" or "bin"
    size: tuple[float, float] = (0.6, 0.45)  # inner x, y extent of the drop area (m)
    wall_height: float = 0.12  # bin walls
    wall: float = 0.01  # bin wall thickness

    def boxes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(half extents, centre) of the static boxes; the top of the floor is z = 0."""
        sx, sy = self.size
        if self.kind == "table":
            return [(np.array([sx / 2 + 0.15, sy / 2 + 0.15, 0.02]), np.array([0, 0, -0.02]))]
        w, h = self.wall, self.wall_height
        return [(np.array([sx / 2 + w, sy / 2 + w, w / 2]), np.array([0, 0, -w / 2])),
                (np.array([w / 2, sy / 2 + w, h / 2]), np.array([sx / 2 + w / 2, 0, h / 2])),
                (np.array([w / 2, sy / 2 + w, h / 2]), np.array([-sx / 2 - w / 2, 0, h / 2])),
                (np.array([sx / 2, w / 2, h / 2]), np.array([0, sy / 2 + w / 2, h / 2])),
                (np.array([sx / 2, w / 2, h / 2]), np.array([0, -sy / 2 - w / 2, h / 2]))]


@dataclass
class DropResult:
    poses: list[np.ndarray]  # T_world_obj per dropped object
    steps: int
    attempts: int
    rest_motion_m: float  # largest translation of any object over the last REST_STEPS steps
    rest_rotation_deg: float
    clutter: list[np.ndarray] = field(default_factory=list)  # T_world_obj of the clutter
    kept: list[int] = field(default_factory=list)  # which clutter items: the rest fell off
    #: per object (datagen.scene.placement.resting_state): standing / lying / leaning
    rest: list[dict] = field(default_factory=list)


@dataclass
class Physics:
    """One physics client per worker process, reset for every drop."""

    support: Support = field(default_factory=Support)
    max_steps: int = 2400
    max_attempts: int = 5
    bc: BulletClient = field(init=False, repr=False)
    _shapes: dict[str, int] = field(init=False, default_factory=dict)
    _bodies: dict[str, list[int]] = field(init=False, default_factory=dict)
    _com: dict[str, np.ndarray] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        self.bc = BulletClient()

    def _reset(self, table: np.ndarray | None = None) -> None:
        """A fresh world for every drop: Bullet keeps contact caches and solver state that
        would make a scene depend on the scenes simulated before it in this process."""
        p = self.bc
        p.resetSimulation()
        self._shapes.clear()
        self._bodies.clear()
        p.setGravity(0, 0, -9.81)
        p.setTimeStep(TIME_STEP)
        boxes = self.support.boxes()
        if table is not None and self.support.kind == "table":
            x0, y0, x1, y1 = table
            boxes = [(np.array([(x1 - x0) / 2, (y1 - y0) / 2, 0.02]),
                      np.array([(x0 + x1) / 2, (y0 + y1) / 2, -0.02]))]
        for half, centre in boxes:
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist())
            b = p.createMultiBody(0, col, basePosition=centre.tolist())
            p.changeDynamics(b, -1, lateralFriction=0.8)

    def close(self) -> None:
        self.bc.close()

    def _body(self, model: ObjectModel, k: int) -> int:
        p = self.bc
        pool = self._bodies.setdefault(model.name, [])
        while len(pool) <= k:
            if model.name not in self._shapes:
                self._shapes[model.name] = p.createCollisionShape(
                    p.GEOM_MESH, fileName=str(collision_file(model)))
            phys = model.spec.physics
            com = centre_of_mass(model)
            self._com[model.name] = com
            b = p.createMultiBody(phys.mass, self._shapes[model.name], basePosition=[0, 0, -10],
                                  baseInertialFramePosition=com.tolist())
            # rolling/spinning friction and damping: spheres and cylinders come to rest on a
            # table within a second instead of rolling off it
            p.changeDynamics(b, -1, lateralFriction=phys.friction, restitution=phys.restitution,
                             rollingFriction=ROLLING_FRICTION, spinningFriction=ROLLING_FRICTION,
                             linearDamping=0.1, angularDamping=0.3, collisionMargin=MARGIN)
            pool.append(b)
        return pool[k]

    def _settle(self, bodies: list[int], steps: int) -> tuple[bool, list[list[tuple]], int]:
        """Step until `bodies` are at rest, one has fallen off, or max_steps in all: (at
        rest, the pose history of the last REST_STEPS steps, steps taken so far)."""
        p = self.bc
        history: list[list[tuple]] = []
        rest = False
        while steps < self.max_steps and not rest:
            for _ in range(CHECK_EVERY):
                p.stepSimulation()
            steps += CHECK_EVERY
            history.append([p.getBasePositionAndOrientation(b) for b in bodies])
            if any(pose[0][2] < -0.1 for pose in history[-1]):
                break  # fell off: no need to wait for the rest
            history = history[-REST_STEPS // CHECK_EVERY - 1:]
            if len(history) > REST_STEPS // CHECK_EVERY:
                move, turn = _motion(history[0], history[-1])
                rest = move < REST_MOTION and turn < REST_TURN_DEG
        return rest, history, steps

    def _poses(self, bodies: list[int], models: list[ObjectModel]) -> list[np.ndarray]:
        # pybullet reports the centre-of-mass frame; the object frame is offset by -com
        now = [self.bc.getBasePositionAndOrientation(b) for b in bodies]
        return [make_T(R_from_quat_xyzw(np.asarray(quat)), pos) @
                make_T(np.eye(3), -self._com[m.name])
                for (pos, quat), m in zip(now, models, strict=True)]

    def _off_table(self, poses: list[np.ndarray], n: int, table: np.ndarray | None,
                   area: np.ndarray) -> list[bool]:
        """Per body: fell off (objects: beyond the drop area + 5 cm, or with a drawn
        `table` beyond its top; clutter: beyond where it was dropped + 3 cm)."""
        sx, sy = self.support.size
        if table is None or self.support.kind != "table":
            off = [abs(T[0, 3]) > sx / 2 + 0.05 or abs(T[1, 3]) > sy / 2 + 0.05 or
                   T[2, 3] < -0.05 for T in poses[:n]]
        else:
            off = [bool(T[2, 3] < -0.05 or np.any(T[:2, 3] < area[:2]) or
                        np.any(T[:2, 3] > area[2:])) for T in poses[:n]]
        return off + [bool(T[2, 3] < -0.05 or np.any(T[:2, 3] < area[:2] - 0.03) or
                           np.any(T[:2, 3] > area[2:] + 0.03)) for T in poses[n:]]

    def _penetrations(self, bodies: list[int], n: int) -> tuple[bool, set[int]]:
        """Contacts deeper than PENETRATION_TOL: whether two objects (the first n bodies)
        interpenetrate, and which clutter bodies something sank into."""
        index = {b: k for k, b in enumerate(bodies)}
        deep, sunk = False, set()
        for b in bodies:
            for c in self.bc.getContactPoints(bodyA=b):
                if c[8] >= -PENETRATION_TOL or c[2] not in index:
                    continue  # shallow, or the support
                lo, hi = sorted((index[b], index[c[2]]))
                if hi < n:
                    deep = True
                else:
                    sunk.add(hi)
        return deep, sunk

    def start(self, models: Sequence[ObjectModel], clutter: Sequence[ObjectModel] = (),
              table: np.ndarray | None = None) -> tuple[list[int], np.ndarray]:
        """A fresh world with a body per model and clutter piece (objects first), all parked
        below the support: the bodies and the area clutter may lie in (x0, y0, x1, y1)."""
        self._reset(table)
        counts: dict[str, int] = {}
        bodies = []
        for m in [*models, *clutter]:
            bodies.append(self._body(m, counts.get(m.name, 0)))
            counts[m.name] = counts.get(m.name, 0) + 1
        sx, sy = self.support.size
        margin = 0.12 if self.support.kind == "table" else -0.02
        area = np.array([-sx / 2 - margin, -sy / 2 - margin, sx / 2 + margin, sy / 2 + margin])
        if table is not None and self.support.kind == "table":
            area = np.asarray(table, np.float64) + [0.03, 0.03, -0.03, -0.03]
        return bodies, area

    def set_pose(self, body: int, model: ObjectModel, T_world_obj: np.ndarray) -> None:
        """Put `body` (of `model`) at rest at the object pose T_world_obj."""
        com = T_world_obj[:3, :3] @ self._com[model.name] + T_world_obj[:3, 3]
        self.bc.resetBasePositionAndOrientation(
            body, com.tolist(), quat_xyzw_from_R(T_world_obj[:3, :3]).tolist())
        self.bc.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0])

    def park(self, body: int, k: int) -> None:
        """Take body k out of the scene: far below the support, static."""
        self.bc.resetBasePositionAndOrientation(body, [50.0 + k, 0, -10], [0, 0, 0, 1])
        self.bc.changeDynamics(body, -1, mass=0)

    def distance(self, body: int, others: Sequence[int], within: float) -> float:
        """The smallest distance between the collision shapes of `body` and `others`,
        or `within` if none is closer (negative: they interpenetrate)."""
        d = within
        for o in others:
            for c in self.bc.getClosestPoints(body, o, within):
                d = min(d, float(c[8]))
        return d

    def settle_checked(self, bodies: list[int], models: Sequence[ObjectModel],
                       clutter: Sequence[ObjectModel], settle: int, table: np.ndarray | None,
                       area: np.ndarray, parked: frozenset[int] = frozenset()
                       ) -> tuple[DropResult | None, set[int]]:
        """Simulate from the poses the bodies have until the first `settle` are at rest;
        clutter something sank into is parked and the rest settles again (3 rounds). The
        result (attempts 1), or None where an object fell off, two interpenetrate or they
        did not come to rest; and the clutter bodies parked. `parked`: bodies (indices) out
        of the scene from the start."""
        removed: set[int] = set(parked)
        steps = 0
        n = len(models)
        for _round in range(3):  # settle; again after taking out clutter an object sank in
            rest, history, steps = self._settle(bodies[:settle], steps)
            poses = self._poses(bodies, [*models, *clutter])
            off = self._off_table(poses, n, table, area)
            deep, sunk = self._penetrations(bodies, n)
            if not sunk - removed or deep:
                break
            for k in sunk - removed:
                self.park(bodies[k], k)
            removed |= sunk
        deep = deep or bool(sunk - removed)
        fell = any(off[:n])
        if fell or deep or not rest:
            log.debug("settling rejected (fell %s, penetrating %s, at rest %s)", fell, deep,
                      rest)
            return None, removed
        motion, turn = _motion(history[0], history[-1])
        kept = [k for k in range(n, len(bodies)) if not off[k] and k not in removed]
        return DropResult(poses[:n], steps, 1, motion, turn, [poses[k] for k in kept],
                          [k - n for k in kept]), removed

    def unpark(self, bodies: list[int], clutter: Sequence[ObjectModel], n: int,
               parked: set[int]) -> None:
        """Give parked clutter bodies their mass back (a new attempt)."""
        for k in parked:
            self.bc.changeDynamics(bodies[k], -1, mass=clutter[k - n].spec.physics.mass)

    def _stand_at_edge(self, body: int, model: ObjectModel, area: np.ndarray,
                       rng: np.random.Generator) -> None:
        """A piece of AT_EDGE (a monitor) standing as it lies in its mesh at a random spot
        of the band along one edge of `area`, its front to the middle (turned by up to 15
        degrees), just above the support: it does not fall and tumble like the rest."""
        side = int(rng.integers(4))
        yaw = EDGE_YAW[side] + rng.uniform(-0.26, 0.26)
        R = rot_z(yaw)
        hull = np.asarray(model.mesh.convex_hull.vertices) @ R.T
        band = edge_band(area, side, AT_EDGE[model.name])
        lo, hi = band[:2] - hull[:, :2].min(0), band[2:] - hull[:, :2].max(0)
        across = 1 if side < 2 else 0  # the axis across the edge
        for a in (0, 1):  # a piece deeper than the band keeps to the table's edge
            if lo[a] > hi[a]:
                v = ((hi[a] if side in (0, 2) else lo[a]) if a == across
                     else (lo[a] + hi[a]) / 2)
                lo[a] = hi[a] = v
        xy = rng.uniform(lo, hi)
        self.set_pose(body, model, make_T(R, np.array([xy[0], xy[1],
                                                      0.0005 - hull[:, 2].min()])))

    def drop(self, models: list[ObjectModel], rng: np.random.Generator,
             settle: int | None = None, clutter: Sequence[ObjectModel] = (),
             table: np.ndarray | None = None) -> DropResult:
        """Drop `models` from random poses above the support; retry a scene whose objects
        fall off or interpenetrate (up to max_attempts). The drop ends when the first
        `settle` bodies (default: all) are at rest: unannotated distractors (spheres, tori)
        may still be rolling in the pose snapshot, which is what is rendered. `clutter` falls
        first, lowest, anywhere on the support (a table: also its 15 cm margin), so the
        objects land on and among it, but for a piece of AT_EDGE (a monitor), which stands
        at an edge facing the middle; the poses of the items that stayed on the support are
        `DropResult.clutter` (which: `kept`). A piece something sank into is taken out and
        the rest settles again (so nothing rests on a piece that is not there). `table`
        (x0, y0, x1, y1): the table top's rectangle (a drawn room's table) instead of the
        drop area and a 15 cm margin."""
        settle = len(models) if settle is None else settle
        p = self.bc
        bodies, area = self.start(models, clutter, table)
        sx, sy = self.support.size
        nc = len(clutter)
        # the rest start above a standing monitor's top, not inside it
        above = max((float(m.mesh.bounds[1, 2] - m.mesh.bounds[0, 2]) for m in clutter
                     if m.name in AT_EDGE), default=0.0)
        removed: set[int] = set()  # clutter taken out in the last attempt
        for attempt in range(1, self.max_attempts + 1):
            self.unpark(bodies, clutter, len(models), removed)
            for k, b in enumerate(bodies):
                if k >= len(models) and clutter[k - len(models)].name in AT_EDGE:
                    self._stand_at_edge(b, clutter[k - len(models)], area, rng)
                    continue
                if k < len(models):
                    xy = rng.uniform([-0.35 * sx, -0.35 * sy], [0.35 * sx, 0.35 * sy])
                    z = 0.12 + 0.09 * (k + nc)
                else:
                    xy = rng.uniform(area[:2], area[2:])
                    z = 0.12 + 0.09 * (k - len(models))
                pos = [float(xy[0]), float(xy[1]), z + above]
                quat = quat_xyzw_from_R(random_rotation(rng))  # of the centre-of-mass frame
                p.resetBasePositionAndOrientation(b, pos, quat.tolist())
                p.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0])
            result, removed = self.settle_checked(bodies, models, clutter, settle, table, area)
            if result is not None:
                result.attempts = attempt
                return result
        raise RuntimeError(f"no stable drop of {len(models)} objects in {self.max_attempts} "
                           "attempts: use a larger support or fewer objects")
