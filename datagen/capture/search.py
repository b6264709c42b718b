"""Per object of a capture: the starting poses (the guess and a neighbourhood of it, or
global FPFH + RANSAC hypotheses), each refined by ICP and verified against the frames; the
best one, written when it clears the gates, else refused with the gates it failed.

A pose found without a guess (--global) is written only when a second, independent start
converged on it (two of the top RANSAC hypotheses, refined, within CONVERGED_M of each
other) or when it clears a higher bar (confidence >= GLOBAL_CONFIDENCE): one lucky start
that fits a wrong place well is what a confident wrong pose looks like."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from datagen.capture.propagate import keep_spin
from datagen.capture.reader import Capture
from datagen.capture.register import (
    SCALES,
    Fit,
    ModelCloud,
    explained,
    global_hypotheses,
    overlap,
    refine,
)
from datagen.capture.verify import Occluders, Views, verify
from datagen.errors import InputError
from datagen.specs.load import ObjectModel

#: a pose with more of its surface inside an object already placed (or the other way
#: round) is refused
MAX_OVERLAP = 0.05
#: --global: two refined poses this close (mean distance between the model's surface
#: points, nearest to nearest: symmetric poses agree) confirm each other
CONVERGED_M = 0.003
#: --global: an unconfirmed pose needs at least this confidence
GLOBAL_CONFIDENCE = 0.85
#: the neighbourhood of a guess: spins about the up axis (degrees), shifts along the
#: support plane (metres), turns about the object's own axes (degrees)
SPIN_DEG = (-20.0, 20.0)
#: a guess whose own refinement clears the gates with this confidence is not searched
#: around (the neighbourhood is for the guesses that land off the object)
SURE_CONFIDENCE = 0.9
SHIFT_M = 0.02
TURN_DEG = 15.0


@dataclass(frozen=True)
class Gates:
    """What a pose must clear to be written (label-icp's --min-coverage, ...)."""

    min_coverage: float = 0.7
    min_fitness: float = 0.3
    max_free_space: float = 0.2
    min_silhouette: float = 0.5


@dataclass
class Search:
    """What registering the objects of one capture reads, once per run."""

    views: Views  # the frames, trajectory, support plane and sensor edge band
    scene: object  # open3d PointCloud: the fused scene without its support plane
    gates: Gates
    global_init: bool = False
    strict: bool = False  # the first refusal raises

    @property
    def cap(self) -> Capture:
        return self.views.cap


@dataclass
class Candidate:
    """One refined starting pose and what the frames say of it."""

    fit: Fit
    start: int  # the independent start it comes from (the guess: 0; --global: RANSAC run)
    overlap: float = 0.0  # the largest share inside an object placed, or holding one
    inside: str = ""  # that object

    @property
    def key(self) -> tuple[bool, float]:
        """Ranks candidates: not inside another object first, then by score (rounded: ties,
        a bowl's spin that ICP's float noise moves, go to the first, so that a rerun picks
        the same pose)."""
        return self.overlap <= MAX_OVERLAP, round(self.fit.score, 3)


@dataclass
class Placed:
    """The objects written so far (they may not overlap; they hide what is behind them)."""

    models: list[ModelCloud] = field(default_factory=list)
    fits: list[Fit] = field(default_factory=list)

    def add(self, mc: ModelCloud, fit: Fit) -> None:
        self.models.append(mc)
        self.fits.append(fit)

    def pairs(self, skip: str = "") -> list[tuple[ModelCloud, np.ndarray]]:
        return [(mc, f.T_world_obj) for mc, f in zip(self.models, self.fits, strict=True)
                if f.name != skip]


def register_objects(s: Search, models: list[ObjectModel], clouds: list[ModelCloud],
                     inits: dict, tick: Callable[[], None] | None = None
                     ) -> tuple[list[Fit | None], list[dict]]:
    """Per object its fit, or None when refused (with `strict` the first refusal raises);
    and the refusals (refusal()). An object refused is tried once more at the end, with
    every object placed by then hiding what it hides (a partial view judged on what could
    be seen)."""
    for m in models:
        if m.name not in inits and not s.global_init:
            raise InputError(f"no initial pose for {m.name!r}: give it in --init init.yaml "
                             "or pass --global")
    placed = Placed()
    found: list[Fit | None] = []
    reasons: dict[int, tuple[Candidate | None, list[str], int]] = {}
    search = s.scene
    for k, (m, mc) in enumerate(zip(models, clouds, strict=True)):
        if tick is not None and k:  # the one before is done
            tick()
        best, failed = _one(s, m, mc, inits.get(m.name), search, placed)
        found.append(None if failed else _accepted(m, best))
        if failed:
            reasons[k] = best, failed, len(placed.fits)
            continue
        assert best is not None
        placed.add(mc, best.fit)
        # the next objects are refined (and searched for) on what is left: a neighbour's
        # face cannot pull a thin object onto itself
        search = explained(search, mc, best.fit.T_world_obj)
    for k in sorted(reasons):  # again, with the objects placed after it
        best0, _, n_placed = reasons[k]
        if len(placed.fits) == n_placed:
            continue
        m, mc = models[k], clouds[k]
        best, failed = _one(s, m, mc, inits.get(m.name), search, placed)
        if not failed:
            assert best is not None
            found[k] = _accepted(m, best)
            best.fit.notes.append("registered once the other objects were placed (they "
                                  "hide part of it)")
            placed.add(mc, best.fit)
        elif best0 is None or (best is not None and best.key > best0.key):
            reasons[k] = best, failed, n_placed
    if s.strict and reasons and any(found[k] is None for k in reasons):
        k = next(k for k in sorted(reasons) if found[k] is None)
        r = refusal(models[k], *reasons[k][:2])
        raise InputError(f"object {r['name']!r}: {r['reason']}: is it in the scene, and is "
                         "its initial pose near it? (--strict: nothing written)", s.cap.root)
    if tick is not None and models:
        tick()
    refused = [refusal(models[k], *reasons[k][:2]) for k in sorted(reasons)
               if found[k] is None]
    if models and len(refused) == len(models):
        raise InputError("no object could be registered, nothing written: " +
                         "; ".join(f"{r['name']}: {r['reason']}" for r in refused),
                         s.cap.root)
    return found, refused


def _one(s: Search, m: ObjectModel, mc: ModelCloud, init: tuple[str, np.ndarray] | None,
         search: object, placed: Placed) -> tuple[Candidate | None, list[str]]:
    """The best candidate for one object and the gates it fails (none: write it)."""
    t0 = time.perf_counter()
    occ = Occluders(s.views, placed.pairs(skip=m.name))
    if init is not None:
        kind, T0 = init
        # a guess may be 3 cm and 20 degrees off: refine it from 4 cm and from 2 cm (at
        # 4 cm a neighbour can pull a thin object away); its neighbourhood from 2 cm
        starts: list[tuple[int, np.ndarray, tuple[float, ...]]] = \
            [(0, T0, SCALES), (0, T0, SCALES[1:])]
        cands = _refined(s, m, mc, kind, starts, occ, placed, search)
        first = max(cands, key=lambda c: c.key)
        if _failed(first, s.gates) or first.fit.confidence < SURE_CONFIDENCE:
            more = [(0, T, SCALES[1:]) for T in neighbourhood(T0, mc, _up(s.views))]
            cands += _refined(s, m, mc, kind, more, occ, placed, search)
            starts += more
        n = len(starts)
    else:
        hyps = global_hypotheses(search, mc)
        cands = _refined(s, m, mc, "global", [(k, T, SCALES[1:])
                                              for k, T in enumerate(hyps)], occ, placed, search)
        polished, n = _polished(s, m, mc, cands, occ, placed, search)
        cands, n = cands + polished, n + len(hyps)
        if not cands or _failed(max(cands, key=lambda c: c.key), s.gates):
            blobs = blob_starts(search, mc, _up(s.views))
            cands += _refined(s, m, mc, "global", blobs, occ, placed, search)
            n += len(blobs)
    if not cands:
        return None, ["no hypothesis: the global search found no match in the scene"]
    best = max(cands, key=lambda c: c.key)  # max keeps the first of equal keys
    best.fit.hypotheses = n
    best.fit.seconds = time.perf_counter() - t0
    failed = _failed(best, s.gates)
    if init is None and not failed:
        failed = _confirmed(best, cands, mc)
    return best, failed


def neighbourhood(T0: np.ndarray, mc: ModelCloud, up: np.ndarray) -> list[np.ndarray]:
    """Starting poses around a guess T_world_obj: spun about the up axis through the
    object's centre (SPIN_DEG), slid SHIFT_M each way along the support plane, and turned
    TURN_DEG each way about each of the object's own axes."""
    from scipy.spatial.transform import Rotation

    c = T0[:3, :3] @ mc.centre + T0[:3, 3]
    out = []
    for deg in SPIN_DEG:
        R = Rotation.from_rotvec(up * np.radians(deg)).as_matrix()
        T = np.array(T0)
        T[:3, :3] = R @ T0[:3, :3]
        T[:3, 3] = R @ (T0[:3, 3] - c) + c
        out.append(T)
    e1 = np.cross(up, [1.0, 0, 0] if abs(up[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    for e in (e1, np.cross(up, e1)):
        for sign in (-1, 1):
            T = np.array(T0)
            T[:3, 3] += sign * SHIFT_M * e
            out.append(T)
    for axis in range(3):
        for sign in (-1, 1):
            R = Rotation.from_rotvec(np.eye(3)[axis] * np.radians(sign * TURN_DEG)).as_matrix()
            turn = np.eye(4)
            turn[:3, :3] = R
            turn[:3, 3] = mc.centre - R @ mc.centre
            out.append(T0 @ turn)
    return out


def _refined(s: Search, m: ObjectModel, mc: ModelCloud, kind: str,
             starts: Sequence[tuple[int, np.ndarray, tuple[float, ...]]], occ: Occluders,
             placed: Placed, cloud: object) -> list[Candidate]:
    """Each start refined (ICP over its scales, on `cloud`: the scene without what the
    objects placed explain) and verified; starts that converge on a pose already verified
    (within 1 mm and 0.5 degrees) are verified once."""
    sym = m.spec.symmetry
    out: list[Candidate] = []
    for start, T0, scales in starts:
        T, fitness, rmse = refine(cloud, mc, T0, scales)
        if sym.type == "continuous" and sym.axis is not None:
            # the spin about the axis is unobservable: ICP's float noise turns it from
            # run to run; keep the start's spin
            T = keep_spin(T0, T, np.asarray(sym.axis, float),
                          np.asarray(sym.offset, float) / 1000)
        same = next((c for c in out if _close(c.fit.T_world_obj, T)), None)
        if same is not None:
            if same.start != start:  # a second start on the same pose
                out.append(Candidate(replace(same.fit, notes=[]), start, same.overlap,
                                     same.inside))
            continue
        ev = verify(mc, T, s.views, occ)
        f = Fit(m.name, T, fitness, rmse, ev.coverage, kind, len(starts),
                free_space=ev.free_space, silhouette=ev.silhouette, colour=ev.colour)
        share, name = _overlap(mc, T, placed, m.name)
        out.append(Candidate(f, start, share, name))
    return out


def _polished(s: Search, m: ObjectModel, mc: ModelCloud, cands: list[Candidate],
              occ: Occluders, placed: Placed, cloud: object) -> tuple[list[Candidate], int]:
    """--global: the best candidates of the two best starts refined again, from 4 cm and
    from the spins and slides of the guess neighbourhood (RANSAC's pose is a start, not an
    answer: a mug turned about its axis fits its body as well); and the starts tried."""
    by_start: dict[int, Candidate] = {}
    for c in cands:
        if c.start not in by_start or c.key > by_start[c.start].key:
            by_start[c.start] = c
    top = sorted(by_start.values(), key=lambda c: c.key, reverse=True)[:2]
    up = _up(s.views)
    more: list[Candidate] = []
    n = 0
    for c in top:
        T = c.fit.T_world_obj
        starts = [(c.start, T, SCALES)] + \
            [(c.start, Tn, SCALES[1:]) for Tn in neighbourhood(T, mc, up)[:6]]
        more += _refined(s, m, mc, "global", starts, occ, placed, cloud)
        n += len(starts)
    return more, n


def blob_starts(cloud, mc: ModelCloud, up: np.ndarray,  # noqa: ANN001 - open3d cloud
                blobs: int = 2) -> list[tuple[int, np.ndarray, tuple[float, ...]]]:
    """--global, where RANSAC's poses all fail: starts at the largest clusters of the scene
    left (the points no object placed explains) of about the model's size, the model's
    centre on the cluster's, each of its six axis directions along `up`, spun 0/90/180/270
    degrees about it. The starts at one cluster are one start (id 1000 + the cluster's
    rank): poses they converge on confirm nothing (a cluster of something else draws them
    all to one wrong place), so such a pose is written only when a RANSAC start agrees or
    its confidence clears GLOBAL_CONFIDENCE."""
    from scipy.spatial.transform import Rotation

    pts = np.asarray(cloud.points)
    if len(pts) < 50:
        return []
    labels = np.asarray(cloud.cluster_dbscan(eps=0.01, min_points=10))
    sizes = np.bincount(labels[labels >= 0]) if (labels >= 0).any() else np.zeros(0, int)
    out: list[tuple[int, np.ndarray, tuple[float, ...]]] = []
    for rank, lab in enumerate(np.argsort(-sizes)[:4]):
        blob = pts[labels == lab]
        extent = float(np.linalg.norm(blob.max(0) - blob.min(0)))
        if len(blob) < 50 or not 0.3 * mc.diameter < extent < 1.5 * mc.diameter:
            continue
        centre = blob.mean(0)
        for axis in range(6):
            a = np.eye(3)[axis % 3] * (1 if axis < 3 else -1)
            R0, _ = Rotation.align_vectors(up[None], a[None])
            for spin in (0, 90, 180, 270):
                R = Rotation.from_rotvec(up * np.radians(spin)) * R0
                T = np.eye(4)
                T[:3, :3] = R.as_matrix()
                T[:3, 3] = centre - T[:3, :3] @ mc.centre
                out.append((1000 + rank, T, SCALES[1:]))
        if len(out) >= 24 * blobs:
            break
    return out


def _failed(c: Candidate, g: Gates) -> list[str]:
    f = c.fit
    out = []
    if f.coverage < g.min_coverage:
        out.append(f"coverage {f.coverage:.2f} < {g.min_coverage}")
    if f.fitness < g.min_fitness:
        out.append(f"fitness {f.fitness:.2f} < {g.min_fitness}")
    if f.free_space > g.max_free_space:
        out.append(f"free space {f.free_space:.2f} > {g.max_free_space}")
    if f.silhouette < g.min_silhouette:
        out.append(f"silhouette {f.silhouette:.2f} < {g.min_silhouette}")
    if c.overlap > MAX_OVERLAP:
        out.append(f"{c.overlap:.0%} of the surfaces inside {c.inside} (at most "
                   f"{MAX_OVERLAP:.0%})")
    return out


def _confirmed(best: Candidate, cands: list[Candidate], mc: ModelCloud) -> list[str]:
    """--global: [] when another start converged on the best pose or its confidence
    clears GLOBAL_CONFIDENCE, else the reason it is not written."""
    others = [c for c in cands if c.start != best.start and c.overlap <= MAX_OVERLAP]
    second = max(others, key=lambda c: c.key) if others else None
    if second is not None and \
            pose_distance(mc, best.fit.T_world_obj, second.fit.T_world_obj) < CONVERGED_M:
        best.fit.notes.append("--global: confirmed by a second start (another RANSAC "
                              "hypothesis converged on the same pose)")
        return []
    if best.fit.confidence >= GLOBAL_CONFIDENCE:
        best.fit.notes.append(f"--global: one start found it (the next best is elsewhere); "
                              f"its confidence clears {GLOBAL_CONFIDENCE}")
        return []
    where = "no other start" if second is None else \
        f"the next best start lies {1000 * pose_distance(mc, best.fit.T_world_obj, second.fit.T_world_obj):.0f} mm away"  # noqa: E501
    return [f"--global: not confirmed ({where}) and confidence "
            f"{best.fit.confidence:.2f} < {GLOBAL_CONFIDENCE}"]


def pose_distance(mc: ModelCloud, T_a: np.ndarray, T_b: np.ndarray, n: int = 500) -> float:
    """Mean distance (metres) from the model's surface points posed at T_a to the nearest
    of them posed at T_b (ADD-S between two poses: a symmetric object's equivalent poses
    are at 0)."""
    from scipy.spatial import cKDTree

    pts = mc.points[:: max(1, len(mc.points) // n)]
    a = pts @ T_a[:3, :3].T + T_a[:3, 3]
    b = mc.points @ T_b[:3, :3].T + T_b[:3, 3]
    return float(cKDTree(b).query(a)[0].mean())


def _close(T_a: np.ndarray, T_b: np.ndarray) -> bool:
    dR = T_a[:3, :3].T @ T_b[:3, :3]
    angle = np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))
    return bool(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]) < 0.001 and angle < 0.5)


def _overlap(mc: ModelCloud, T: np.ndarray, placed: Placed, me: str) -> tuple[float, str]:
    """The largest share of either surface inside the other, over the objects placed."""
    worst, name = 0.0, ""
    for mc2, f2 in zip(placed.models, placed.fits, strict=True):
        if f2.name == me:
            continue
        share = max(overlap(mc, T, mc2, f2.T_world_obj), overlap(mc2, f2.T_world_obj, mc, T))
        if share > worst:
            worst, name = share, f2.name
    return worst, name


def _up(views: Views) -> np.ndarray:
    """The up direction (world): the support plane's normal, else the first camera's up."""
    if views.plane is not None:
        n = np.asarray(views.plane[:3], float)
        return n / np.linalg.norm(n)
    return -views.poses[0][:3, 1]


def _accepted(m: ObjectModel, best: Candidate | None) -> Fit:
    assert best is not None
    sym = m.spec.symmetry
    if sym.type == "continuous":
        best.fit.notes.append(f"continuous symmetry about {list(sym.axis or ())}: the spin "
                              "about that axis is unobservable (any spin fits as well)")
    elif sym.type == "discrete":
        best.fit.notes.append(f"discrete symmetry: the pose is one of "
                              f"{len(sym.transforms) + 1} equivalent ones")
    return best.fit


def refusal(m: ObjectModel, best: Candidate | None, failed: list[str]) -> dict:
    """What dataset.json's `refused` says of an object: the gates its best pose failed and
    that pose's evidence (null without one)."""
    f = None if best is None else best.fit

    def r(v: float) -> float | None:
        return None if f is None else round(v, 4)

    return {"name": m.name, "obj_id": m.id,
            "reason": "no pose good enough to write (" + "; ".join(failed) + ")",
            "failed": failed,
            "coverage": r(f.coverage) if f else None, "fitness": r(f.fitness) if f else None,
            "free_space": r(f.free_space) if f else None,
            "silhouette": r(f.silhouette) if f else None,
            "confidence": r(f.confidence) if f else None,
            "overlap": None if best is None else round(best.overlap, 4),
            "T_world_obj": None if f is None else [[float(x) for x in row]
                                                   for row in f.T_world_obj]}
