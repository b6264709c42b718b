"""Per object of a capture: the starting poses (a guess and the guess turned, or global
FPFH + RANSAC hypotheses), each refined by ICP and verified against the frames; the best
one, written when it clears the gates, else refused with its reason."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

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
from datagen.capture.verify import FrameCache, verify
from datagen.errors import InputError
from datagen.specs.load import ObjectModel

#: a hypothesis with more of its surface inside an object already placed (or the other
#: way round) is dropped
MAX_OVERLAP = 0.05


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

    cap: Capture
    poses: list[np.ndarray]  # T_world_cam per frame
    scene: object  # open3d PointCloud: the fused scene without its support plane
    depth: dict[int, np.ndarray]
    plane: np.ndarray | None  # the support plane (a, b, c, d), world
    gates: Gates
    global_init: bool = False
    strict: bool = False  # the first refusal raises


def register_objects(s: Search, models: list[ObjectModel], clouds: list[ModelCloud],
                     inits: dict, tick: Callable[[], None] | None = None
                     ) -> tuple[list[Fit | None], list[dict]]:
    """Per object its fit, or None when refused (with `strict` the first refusal raises);
    and the refusals, each {name, obj_id, reason, coverage, fitness}."""
    cap, poses, scene, plane, g = s.cap, s.poses, s.scene, s.plane, s.gates
    fits: list[Fit | None] = []
    refused: list[dict] = []
    placed: list[tuple[ModelCloud, Fit]] = []  # objects may not overlap in space
    frames = FrameCache(cap, s.depth)  # per frame, what verification reads, once per run
    search = scene
    for k, (m, mc) in enumerate(zip(models, clouds, strict=True)):
        if tick is not None and k:  # the one before is done
            tick()
        t_obj = time.perf_counter()
        hyps: list[tuple[str, np.ndarray]] = []
        if m.name in inits:  # the guess, and the guess turned 15 degrees about each axis
            kind, T0 = inits[m.name]
            hyps += [(kind, T0)] + [(kind, _turned(T0, mc.centre, axis, sign * 15.0))
                                    for axis in range(3) for sign in (-1, 1)]
        elif s.global_init:
            hyps += [("global", T) for T in global_hypotheses(search, mc)]
        else:
            raise InputError(f"no initial pose for {m.name!r}: give it in --init init.yaml "
                             "or pass --global")
        best: Fit | None = None
        sym = m.spec.symmetry
        for kind, T0 in hyps:
            # a guess may be 3 cm and 20 degrees off: refine it from 4 cm and from 2 cm (at
            # 4 cm a neighbour can pull a thin object away); RANSAC's hypotheses are closer
            chains = (SCALES[1:],) if kind == "global" else (SCALES, SCALES[1:])
            for scales in chains:
                T, fit, rmse = refine(scene, mc, T0, scales)
                if sym.type == "continuous" and sym.axis is not None:
                    # the spin about the axis is unobservable: ICP's float noise turns it
                    # from run to run; keep the hypothesis' spin
                    T = keep_spin(T0, T, np.asarray(sym.axis, float),
                                  np.asarray(sym.offset, float) / 1000)
                if any(overlap(mc, T, mc2, f2.T_world_obj) > MAX_OVERLAP or
                       overlap(mc2, f2.T_world_obj, mc, T) > MAX_OVERLAP for mc2, f2 in placed):
                    continue  # inside an object already placed
                ev = verify(mc, T, cap, poses, frames, plane)
                f = Fit(m.name, T, fit, rmse, ev.coverage, kind, len(hyps),
                        free_space=ev.free_space, silhouette=ev.silhouette, colour=ev.colour)
                # ties (a bowl's spin: ICP's float noise moves it) go to the first, so
                # that a rerun picks the same pose
                if best is None or round(f.score, 3) > round(best.score, 3):
                    best = f
        if best is not None:
            best.seconds = time.perf_counter() - t_obj
        if best is None or best.coverage < g.min_coverage or \
                best.fitness < g.min_fitness or best.free_space > g.max_free_space or \
                best.silhouette < g.min_silhouette:
            got = "no hypothesis" if best is None else \
                f"coverage {best.coverage:.2f}, fitness {best.fitness:.2f}, free-space " \
                f"violations {best.free_space:.2f}, silhouette {best.silhouette:.2f}"
            reason = (f"no pose good enough to write ({got}; needed coverage >= "
                      f"{g.min_coverage}, fitness >= {g.min_fitness}, free space <= "
                      f"{g.max_free_space}, silhouette >= {g.min_silhouette})")
            if s.strict:
                raise InputError(f"object {m.name!r}: {reason}: is it in the scene, and is its "
                                 "initial pose near it? (--strict: nothing written)", cap.root)
            refused.append({"name": m.name, "obj_id": m.id, "reason": reason,
                            "coverage": None if best is None else round(best.coverage, 4),
                            "fitness": None if best is None else round(best.fitness, 4),
                            "free_space": None if best is None else round(best.free_space, 4),
                            "silhouette": None if best is None else round(best.silhouette, 4)})
            fits.append(None)
            continue
        if sym.type == "continuous":
            best.notes.append(f"continuous symmetry about {list(sym.axis or ())}: the spin "
                              "about that axis is unobservable (any spin fits as well)")
        elif sym.type == "discrete":
            best.notes.append(f"discrete symmetry: the pose is one of "
                              f"{len(sym.transforms) + 1} equivalent ones")
        fits.append(best)
        placed.append((mc, best))
        if s.global_init:
            search = explained(search, mc, best.T_world_obj)
    if tick is not None and models:
        tick()
    if models and len(refused) == len(models):
        raise InputError("no object could be registered, nothing written: " +
                         "; ".join(f"{r['name']}: {r['reason']}" for r in refused), cap.root)
    return fits, refused


def _turned(T: np.ndarray, centre: np.ndarray, axis: int, degrees: float) -> np.ndarray:
    """T_world_obj turned about the object's own `axis` through its centre."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(np.eye(3)[axis] * np.radians(degrees)).as_matrix()
    turn = np.eye(4)
    turn[:3, :3] = R
    turn[:3, 3] = centre - R @ centre
    return T @ turn
