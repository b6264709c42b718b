"""Objects set on a table as people set them (render's `placement`: drop | upright | mixed).

`drop` lets physics drop every object from a random orientation (Falling Things): in a PR
scene of 8 YCB-Video objects none stood; 6 % of objects stood over a small render, against
82 % in five real YCB-Video clips (issue 38). `upright` stands every object on its natural
base: the up axis its spec names (`upright: {up: +z}`), or else the stable pose a person
would choose: of trimesh's stable poses of the convex hull about the centre of mass physics
uses (`compute_stable_poses`), the tallest among the likely ones (LIKELY), so a box stands on
an end and a can on its bottom, while a spoon, whose only likely poses lie, lies. `mixed`
stands STAND_SHARE of the objects, lays the rest down in another stable pose (by its
probability) or leans them against a placed object.

Objects are placed one after another at random positions and turns about the vertical,
where their collision shapes keep GAP from everything placed (pybullet closest points);
resting distractors then, clutter last (a piece with no room left is left out). Physics
then settles the scene with the drop's checks (nothing fell off, nothing interpenetrates,
at rest), so contacts are the simulator's, exact. Each object's resting state is measured
on its settled pose (`resting_state`) and recorded in dataset.json.
"""

from __future__ import annotations

import io
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from datagen.geometry.se3 import rot_z
from datagen.paths import atomic_write_bytes, cache_dir, installed_version
from datagen.scene.physics import (
    AT_EDGE,
    EDGE_YAW,
    DropResult,
    Physics,
    centre_of_mass,
    edge_band,
)
from datagen.specs.load import ObjectModel

log = logging.getLogger(__name__)

Mode = Literal["drop", "upright", "mixed"]
#: a stable pose is likely when trimesh gives it at least this probability (the share of
#: random drops ending in it): below are the edge and corner poses of a scan's hull (a
#: wooden spoon on its tip 0.3 %, a mug on its handle 1.1 %), which no person chooses
LIKELY = 0.02
STANDING_DEG = 20.0  # standing: the up axis within this of the table normal (issue 38)
ON_POSE_DEG = 10.0  # lying: the pose within this of one of the stable poses
#: mixed: shares standing and leaning (the rest lie). Five real YCB-Video clips show 82 %
#: of objects standing (issue 38); leaners a few percent of what people set up
STAND_SHARE = 0.80
LEAN_SHARE = 0.07
LEAN_DEG = (18.0, 32.0)  # a leaner's tilt as placed (physics settles it against its prop)
GAP = 0.003  # m: placed shapes keep at least this from each other
LIFT = 0.0005  # m: placed this far above the support (the 0.05 mm margin and a fall)
TRIES = 30  # positions tried per object
Z = np.array([0.0, 0.0, 1.0])
CACHE_VERSION = 1


@dataclass(frozen=True)
class RestPoses:
    """An object's stable poses on a plane (trimesh, most probable first) and which one it
    stands in. `R[k]` is R_table_obj of pose k (up to a turn about the vertical); `up` the
    object-frame up axis; `signed`: `up` was named by the spec (a mug upside down does not
    stand), else the pose's axis counts either way up (a box stood on either end)."""

    R: np.ndarray  # (k, 3, 3)
    p: np.ndarray  # (k,) probabilities
    height: np.ndarray  # (k,) m, extent of the hull along the table normal
    upright: int
    up: np.ndarray  # (3,) unit, object frame
    signed: bool

    def tilt_deg(self, R_world_obj: np.ndarray) -> float:
        """Angle between the object's up axis and the table normal (world z)."""
        c = float((R_world_obj.T @ Z) @ self.up)
        return float(np.degrees(np.arccos(np.clip(c if self.signed else abs(c), -1, 1))))


_POSES: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # per worker, by digest


def stable_poses(model: ObjectModel) -> tuple[np.ndarray, np.ndarray]:
    """(R (k, 3, 3), probabilities (k,)) of the stable poses of the model's convex hull
    about its centre of mass, most probable first; cached on disk by the model's digest
    (0.3-6 s for a 16k-face scan)."""
    key = f"{model.name}-{model.digest}"
    if key in _POSES:
        return _POSES[key]
    path = cache_dir() / "stable_poses" / f"{key}-{CACHE_VERSION}.npz"
    try:
        with np.load(path) as z:
            if str(z["trimesh"]) == installed_version("trimesh"):
                _POSES[key] = (z["R"], z["p"])
                return _POSES[key]
    except (OSError, KeyError, ValueError):
        pass
    import trimesh

    hull = trimesh.convex.convex_hull(np.asarray(model.mesh.convex_hull.vertices))
    T, p = trimesh.poses.compute_stable_poses(hull, center_mass=centre_of_mass(model),
                                              n_samples=1)
    R, p = np.asarray(T, np.float64)[:, :3, :3], np.asarray(p, np.float64)
    buf = io.BytesIO()
    np.savez(buf, R=R, p=p, trimesh=installed_version("trimesh"))
    try:
        atomic_write_bytes(path, buf.getvalue())
    except OSError:  # a read-only cache is no reason to fail
        pass
    _POSES[key] = (R, p)
    return R, p


_REST: dict[str, RestPoses] = {}  # per worker, by digest


def rest_poses(model: ObjectModel) -> RestPoses:
    """The stable poses and the upright one: the pose nearest the spec's up axis, else
    the tallest likely pose (ties within 2 mm: the more probable)."""
    if model.digest not in _REST:
        if len(_REST) > 256:
            _REST.clear()
        _REST[model.digest] = _rest_poses(model)
    return _REST[model.digest]


def _rest_poses(model: ObjectModel) -> RestPoses:
    R, p = stable_poses(model)
    hull = np.asarray(model.mesh.convex_hull.vertices)
    z = np.einsum("kj,nj->kn", R[:, 2, :], hull)  # heights of the hull's points per pose
    height = z.max(axis=1) - z.min(axis=1)
    spec = model.spec.upright
    if spec is not None:
        up = np.asarray(spec.vector)
        k = int(np.argmax(R[:, 2, :] @ up))  # R_k up: its world z
        return RestPoses(R, p, height, k, up, True)
    likely = p >= LIKELY if (p >= LIKELY).any() else p == p.max()
    tall = np.where(likely, height, -np.inf)
    near = np.flatnonzero(tall >= tall.max() - 0.002)
    k = int(near[np.argmax(p[near])])
    return RestPoses(R, p, height, k, R[k, 2, :].copy(), False)


def resting_state(rp: RestPoses, R_world_obj: np.ndarray) -> dict:
    """How an object rests: standing (up axis within STANDING_DEG of the table normal),
    lying (in one of its stable poses, within ON_POSE_DEG) or leaning (neither: propped
    up by something); the nearest stable pose (index into trimesh's list, most probable
    first) and how far from it."""
    tilt = rp.tilt_deg(R_world_obj)
    normal = R_world_obj.T @ Z  # the table normal in the object frame
    off = np.degrees(np.arccos(np.clip(rp.R[:, 2, :] @ normal, -1, 1)))
    k = int(np.argmin(off))
    state = "standing" if tilt <= STANDING_DEG else \
        "lying" if off[k] <= ON_POSE_DEG else "leaning"
    return {"state": state, "tilt_deg": round(tilt, 2), "stable_pose": k,
            "stable_pose_deg": round(float(off[k]), 2),
            "pose_probability": round(float(rp.p[k]), 4), "upright_pose": rp.upright}


def _tilt(axis: np.ndarray, angle: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()


def _lying_pose(rp: RestPoses, rng: np.random.Generator) -> int | None:
    """A stable pose more than 30 degrees from standing, by its probability."""
    c = rp.R[:, 2, :] @ rp.up
    away = np.flatnonzero((c if rp.signed else np.abs(c)) < np.cos(np.radians(30)))
    if not len(away):
        return None
    w = rp.p[away] / rp.p[away].sum()
    return int(away[rng.choice(len(away), p=w)])


@dataclass
class _Item:
    """One body to place: its model, hull points (object frame) and chosen rotation."""

    k: int  # index among the bodies
    model: ObjectModel
    hull: np.ndarray
    R: np.ndarray
    placed: str  # standing, lying, leaning, distractor, clutter

    def footprint(self) -> tuple[np.ndarray, float, float]:
        """Centre (x, y) of the rotated hull's box, its radius in xy, and the lift that
        puts its lowest point LIFT above the support."""
        pts = self.hull @ self.R.T
        lo, hi = pts[:, :2].min(0), pts[:, :2].max(0)
        c = (lo + hi) / 2
        return c, float(np.linalg.norm(pts[:, :2] - c, axis=1).max()), \
            LIFT - float(pts[:, 2].min())


class Placer:
    """Places one scene's bodies in the physics world (one attempt)."""

    def __init__(self, physics: Physics, bodies: list[int], rng: np.random.Generator) -> None:
        self.ph, self.bodies, self.rng = physics, bodies, rng
        self.placed: list[int] = []  # body indices placed so far
        self.T: dict[int, np.ndarray] = {}

    def _put(self, it: _Item, xy: np.ndarray) -> np.ndarray:
        c, _, lift = it.footprint()
        T = np.eye(4)
        T[:3, :3] = it.R
        T[:3, 3] = [xy[0] - c[0], xy[1] - c[1], lift]
        self.ph.set_pose(self.bodies[it.k], it.model, T)
        return T

    def _clear(self, it: _Item, gap: float = GAP) -> bool:
        others = [self.bodies[j] for j in self.placed]
        return self.ph.distance(self.bodies[it.k], others, gap) >= gap

    def free(self, it: _Item, regions: Sequence[np.ndarray], tries: int = TRIES) -> bool:
        """At a random spot of the regions (x0, y0, x1, y1 of the hull's centre, tried in
        turn) clear of everything placed: placed (True) or not."""
        _, r, _ = it.footprint()
        for t in range(tries):
            reg = regions[min(t * len(regions) // tries, len(regions) - 1)]
            lo, hi = reg[:2] + r, reg[2:] - r
            lo, hi = np.minimum(lo, (lo + hi) / 2), np.maximum(hi, (lo + hi) / 2)
            T = self._put(it, self.rng.uniform(lo, hi))
            if self._clear(it):
                self.placed.append(it.k)
                self.T[it.k] = T
                return True
        return False

    def lean(self, it: _Item, props: list[tuple[int, float]], height: float,
             region: np.ndarray) -> bool:
        """Tilted towards a placed object (of (index, height), at least 40 % of this
        object's `height`) and slid up to it until they touch: placed (True) or not."""
        tall = [j for j, h in props if h >= 0.4 * height]
        if not tall:
            return False
        upright = it.R
        for _ in range(8):
            j = tall[int(self.rng.integers(len(tall)))]
            a = self.rng.uniform(0, 2 * np.pi)
            d = np.array([np.cos(a), np.sin(a), 0.0])
            it.R = _tilt(np.cross(Z, d), np.radians(self.rng.uniform(*LEAN_DEG))) @ upright
            _, r, _ = it.footprint()
            xy = self.T[j][:2, 3] - d[:2] * (r + 0.25)
            for _step in range(40):  # by the closest distance: never into the prop
                self._put(it, xy)
                gap = self.ph.distance(self.bodies[it.k], [self.bodies[j]], 0.5)
                if gap < 0.0015:
                    break
                xy = xy + d[:2] * (gap - 0.001)
            T = self._put(it, xy)
            inside = bool(np.all(xy - r > region[:2]) and np.all(xy + r < region[2:]))
            others = [self.bodies[q] for q in self.placed if q != j]
            if gap < 0.005 and inside and \
                    self.ph.distance(self.bodies[it.k], others, GAP) >= GAP:
                self.placed.append(it.k)
                self.T[it.k] = T
                return True
        it.R = upright
        return False


def _states(rps: list[RestPoses], mode: Mode, rng: np.random.Generator) -> list[tuple[str, int]]:
    """Per object what it is set as and in which stable pose (the leaners: upright)."""
    out = []
    for rp in rps:
        u = rng.random()
        if mode == "upright" or u < STAND_SHARE:
            out.append(("standing", rp.upright))
        elif u < STAND_SHARE + LEAN_SHARE:
            out.append(("leaning", rp.upright))
        else:
            k = _lying_pose(rp, rng)
            out.append(("standing", rp.upright) if k is None else ("lying", k))
    return out


def _regions(ph: Physics, area: np.ndarray, table: np.ndarray | None) -> list[np.ndarray]:
    """Where objects' centres go, tried in turn: near the middle, the drop area, the whole
    table (as far as physics counts an object as still on it); a bin: inside its walls."""
    sx, sy = ph.support.size
    if ph.support.kind == "bin":
        return [np.array([-sx / 2 + 0.005, -sy / 2 + 0.005, sx / 2 - 0.005, sy / 2 - 0.005])]
    regions = [np.array([-f * sx, -f * sy, f * sx, f * sy]) for f in (0.35, 0.5)]
    if table is None:
        return [*regions, np.array([-sx / 2 - 0.05, -sy / 2 - 0.05, sx / 2 + 0.05,
                                    sy / 2 + 0.05])]
    return [*regions, area]


def _place_objects(pl: Placer, models: Sequence[ObjectModel], rps: list[RestPoses],
                   mode: Mode, regions: list[np.ndarray]) -> list[str] | None:
    """The labelled objects, each as drawn (_states): what each was set as, or None where
    one found no room. Props before leaners, the largest first (small ones fit into the
    gaps left); a leaner with nothing to lean on lies."""
    rng = pl.rng
    items = [_Item(k, m, np.asarray(m.mesh.convex_hull.vertices),
                   rot_z(rng.uniform(0, 2 * np.pi)) @ rps[k].R[pose], how)
             for k, (m, (how, pose)) in enumerate(zip(models, _states(rps, mode, rng),
                                                      strict=True))]
    placed = [it.placed for it in items]
    for it in sorted(items, key=lambda it: (it.placed == "leaning", -it.footprint()[1])):
        if it.placed == "leaning":
            props = [(j, float(rps[j].height[rps[j].upright])) for j in pl.placed
                     if j < len(models)]
            if pl.lean(it, props, float(rps[it.k].height[rps[it.k].upright]), regions[-1]):
                continue
            lie = _lying_pose(rps[it.k], rng)
            it.R = rot_z(rng.uniform(0, 2 * np.pi)) @ rps[it.k].R[
                rps[it.k].upright if lie is None else lie]
            placed[it.k] = "lying" if lie is not None else "standing"
        if not pl.free(it, regions):
            return None
    return placed


def _attempt(ph: Physics, bodies: list[int], models: Sequence[ObjectModel], n: int,
             clutter: Sequence[ObjectModel], area: np.ndarray, table: np.ndarray | None,
             mode: Mode, rng: np.random.Generator) -> tuple[list[str], set[int]] | None:
    """Place every body once: what each object was set as and the clutter bodies left
    out; None where an object or distractor found no room."""
    regions = _regions(ph, area, table)
    pl = Placer(ph, bodies, rng)
    placed = _place_objects(pl, models[:n], [rest_poses(m) for m in models[:n]], mode,
                            regions)
    if placed is None:
        return None
    for k in range(n, len(models)):  # resting distractors: any stable pose
        R, p = stable_poses(models[k])
        pose = int(rng.choice(len(p), p=p / p.sum()))
        it = _Item(k, models[k], np.asarray(models[k].mesh.convex_hull.vertices),
                   rot_z(rng.uniform(0, 2 * np.pi)) @ R[pose], "distractor")
        if not pl.free(it, regions[-1:] + [area]):
            return None
    return placed, place_clutter(pl, clutter, len(models), area)


def place_clutter(pl: Placer, clutter: Sequence[ObjectModel], first: int, area: np.ndarray
                  ) -> set[int]:
    """Clutter after what `pl` has placed: each piece (bodies first, first + 1, ..) as it
    lies in its mesh, turned about the vertical, at a random free spot of `area` (x0, y0,
    x1, y1); a piece of AT_EDGE in the band along an edge of the area (the four tried in a
    random order), its front (mesh -y) towards the middle, turned by up to 15 degrees.
    Pieces with no room left are parked: their indices are returned."""
    rng = pl.rng
    left_out = set()
    for c, m in enumerate(clutter):
        it = _Item(first + c, m, np.asarray(m.mesh.convex_hull.vertices), np.eye(3), "clutter")
        if m.name in AT_EDGE:
            ok = False
            for side in rng.permutation(4):  # +y, -y, +x, -x: yaw turns -y to the middle
                yaw = EDGE_YAW[int(side)] + rng.uniform(-0.26, 0.26)
                it.R = rot_z(yaw)
                ok = pl.free(it, [edge_band(area, int(side), AT_EDGE[m.name])], tries=6)
                if ok:
                    break
        else:
            it.R = rot_z(rng.uniform(0, 2 * np.pi))
            ok = pl.free(it, [area], tries=12)
        if not ok:
            pl.ph.park(pl.bodies[it.k], it.k)
            left_out.add(it.k)
    return left_out


def place(ph: Physics, models: list[ObjectModel], rng: np.random.Generator, mode: Mode,
          settle: int | None = None, clutter: Sequence[ObjectModel] = (),
          table: np.ndarray | None = None) -> DropResult:
    """Set the first `settle` models (default: all; the rest are resting distractors) on
    the support as `mode` says, then the clutter around them, and settle them by physics;
    redone (new draws) where physics rejects the scene, up to `ph.max_attempts`; a scene
    that never works is dropped instead (Physics.drop, the same stream). The result's
    `rest` has each object's resting state (`resting_state`) and how it was set
    (`placed`)."""
    n = len(models) if settle is None else settle
    if mode == "drop":
        return with_rest(ph.drop(models, rng, n, clutter, table), models[:n], "drop")
    bodies, area = ph.start(models, clutter, table)
    parked: set[int] = set()
    for attempt in range(1, ph.max_attempts + 1):
        ph.unpark(bodies, clutter, len(models), parked)
        got = _attempt(ph, bodies, models, n, clutter, area, table, mode, rng)
        if got is None:
            log.debug("placement attempt %d: no room for every object", attempt)
            continue
        placed, parked = got
        result, parked = ph.settle_checked(bodies, models, clutter, n, table, area,
                                           frozenset(parked))
        if result is not None:
            result.attempts = attempt
            return with_rest(result, models[:n], placed)
    log.warning("no %s placement of %d objects in %d attempts: dropped instead", mode, n,
                ph.max_attempts)
    return with_rest(ph.drop(models, rng, n, clutter, table), models[:n], "drop")


def with_rest(result: DropResult, models: Sequence[ObjectModel],
              placed: str | Sequence[str]) -> DropResult:
    """`result` with each object's resting state and how it was set (`placed`)."""
    how = [placed] * len(models) if isinstance(placed, str) else list(placed)
    result.rest = [{**resting_state(rest_poses(m), T[:3, :3]), "placed": h}
                   for m, T, h in zip(models, result.poses[:len(models)], how, strict=True)]
    return result
