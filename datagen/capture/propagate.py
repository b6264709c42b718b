"""From one fused pose per object to a pose per frame: T_world_obj as fused, or with
--per-frame polished on each frame's own depth within bounds; and the symmetry helpers the
refinement shares (the spin about a continuous axis kept from a reference pose)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from datagen.capture.reader import Capture
from datagen.capture.register import Fit, ModelCloud, observable_step, refine
from datagen.geometry.se3 import inv_T
from datagen.o3d import load as load_open3d
from datagen.specs.load import ObjectModel


@dataclass(frozen=True)
class PolishBounds:
    """--per-frame: a polished pose may move at most this far from the fused one."""

    max_m: float = 0.01
    max_deg: float = 5.0


def per_frame_poses(bounds: PolishBounds | None, cap: Capture, poses: list[np.ndarray],
                    fits: list[Fit], models: list[ObjectModel], clouds: list[ModelCloud],
                    depth: dict) -> list[list[np.ndarray]]:
    """T_world_obj per frame and object: the fused pose, or with `bounds` (--per-frame)
    the pose refined on that frame's depth when it stays within the bounds. For an object
    with a continuous symmetry only its axis is refined (the spin about it stays the fused
    one: the depth cannot tell it, and part frames would spin from frame to frame)."""
    o3c = load_open3d().core

    from datagen.capture.odometry import depth_limit, frame_cloud

    out = [[f.T_world_obj for f in fits] for _ in range(len(cap))]
    if bounds is None:
        return out
    dmax = depth_limit(depth[0])
    kept = [0] * len(fits)
    for i in range(len(cap)):
        pcd = frame_cloud(cap, depth[i], dmax, stride=2).transform(
            o3c.Tensor(poses[i])).to_legacy()
        for k, (fit, mc, m) in enumerate(zip(fits, clouds, models, strict=True)):
            T, fitness, _ = refine(pcd, mc, fit.T_world_obj, scales=(0.01, 0.004))
            T, _ = observable_step(pcd, mc, fit.T_world_obj, T)
            sym = m.spec.symmetry
            if sym.type == "continuous" and sym.axis is not None:
                T = keep_spin(fit.T_world_obj, T, np.asarray(sym.axis, float),
                              np.asarray(sym.offset, float) / 1000)
            dT = inv_T(fit.T_world_obj) @ T
            moved = float(np.linalg.norm(T[:3, 3] - fit.T_world_obj[:3, 3]))
            turned = float(np.degrees(rotation_angle(dT[:3, :3])))
            if fitness > 0 and moved <= bounds.max_m and turned <= bounds.max_deg:
                out[i][k] = T
            else:
                kept[k] += 1
    for f, n in zip(fits, kept, strict=True):
        f.notes.append(f"--per-frame: polished on each frame's depth; {n} of {len(cap)} "
                       f"frames kept the fused pose (the polish moved it more than "
                       f"{bounds.max_m * 1000:g} mm / {bounds.max_deg:g} deg, "
                       "or found nothing); steps along directions that frame's depth does not "
                       "constrain are dropped")
    return out


def keep_spin(T_ref: np.ndarray, T: np.ndarray, axis: np.ndarray,
              offset: np.ndarray | None = None) -> np.ndarray:
    """T with its rotation replaced by the one closest to T_ref's that carries the object's
    symmetry `axis` (through `offset`, object frame, metres) where T carries it: the
    smallest turn of T_ref's axis onto T's; the axis stays where T puts it."""
    from scipy.spatial.transform import Rotation

    a = T_ref[:3, :3] @ axis
    b = T[:3, :3] @ axis
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    c = np.cross(a, b)
    s = float(np.linalg.norm(c))
    turn = np.eye(3) if s < 1e-9 else \
        Rotation.from_rotvec(c / s * np.arctan2(s, float(a @ b))).as_matrix()
    out = np.array(T, float)
    out[:3, :3] = turn @ T_ref[:3, :3]
    if offset is not None:
        out[:3, 3] += (T[:3, :3] - out[:3, :3]) @ offset
    return out


def rotation_angle(R: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)))
