"""The real YCB-Video clips as label-icp's tests and bench use them (no pytest: the bench
imports this too): a clip's ground truth, and guesses made from it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from scipy.io import loadmat
from scipy.spatial.transform import Rotation

from datagen.geometry.se3 import inv_T


def clip_truth(clip: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """T_world_cam of the first frame and the GT T_cam_obj there, by class name."""
    classes = (clip.parents[1] / "classes.txt").read_text().split()  # data/NNNN -> root
    meta = loadmat(str(sorted(clip.glob("*-meta.mat"))[0]))
    T_cw = np.eye(4)
    T_cw[:3] = meta["rotation_translation_matrix"]
    poses = {}
    for k, c in enumerate(meta["cls_indexes"].ravel()):
        T = np.eye(4)
        T[:3] = meta["poses"][:, :, k]
        poses[classes[int(c) - 1]] = T
    return inv_T(T_cw), poses


def write_guesses(path: Path, T_wc0: np.ndarray, poses: dict, seed: int) -> Path:
    """The GT moved 2 cm and turned 10 degrees about a random axis, per object."""
    rng = np.random.default_rng(seed)
    init = {}
    for name, T in poses.items():
        T = T_wc0 @ T
        d = rng.normal(size=3)
        axis = rng.normal(size=3)
        R = Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.radians(10)).as_matrix()
        Tp = np.array(T)
        Tp[:3, :3] = R @ T[:3, :3]
        Tp[:3, 3] += 0.02 * d / np.linalg.norm(d)
        init[name] = {"T_world_obj": Tp.tolist()}
    path.write_text(yaml.safe_dump(init))
    return path
