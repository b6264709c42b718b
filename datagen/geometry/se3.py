"""Rigid transforms as 4x4 numpy arrays.

Naming: `T_a_b` maps coordinates in frame b to frame a (p_a = T_a_b @ p_b). Metres.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Largest accepted deviation of R^T R from I (max abs entry) and of det(R) from 1.
ORTHONORMAL_TOL = 1e-4


def length(v: object) -> float:
    """The Euclidean length of `v`; inf where it overflows (1e300 m, read from a file),
    without numpy's overflow warning line (the caller refuses it in one line)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.linalg.norm(np.asarray(v, np.float64)))


def make_T(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4x4 transform from rotation R (3, 3) and translation t (3,)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return T


def rot_z(angle: float) -> np.ndarray:
    """The rotation by `angle` (radians) about z (counter-clockwise seen from +z)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def inv_T(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (uses R^T, not a general matrix inverse)."""
    R, t = T[:3, :3], T[:3, 3]
    return make_T(R.T, -R.T @ t)


def transform_points(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply T (4, 4) to points (N, 3); returns (N, 3)."""
    return pts @ T[:3, :3].T + T[:3, 3]


def rotation_error(R: np.ndarray) -> float:
    """How far R is from a proper rotation: max(|R^T R - I|, |det R - 1|)."""
    R = np.asarray(R, dtype=float)
    return float(max(np.abs(R.T @ R - np.eye(3)).max(), abs(np.linalg.det(R) - 1.0)))


def check_pose(T: np.ndarray, tol: float = ORTHONORMAL_TOL) -> str | None:
    """Return None when T is a finite rigid transform, else a short description of the problem."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        return f"pose has shape {T.shape}, expected (4, 4)"
    if not np.all(np.isfinite(T)):
        return "pose contains NaN or inf"
    if not np.allclose(T[3], [0, 0, 0, 1]):
        return "pose last row is not [0, 0, 0, 1]"
    err = rotation_error(T[:3, :3])
    if err > tol:
        return f"rotation is not orthonormal (error {err:.2e} > tolerance {tol:.0e})"
    return None


def quat_xyzw_from_R(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) — the pybullet order — from a rotation matrix."""
    from scipy.spatial.transform import Rotation  # (~0.2 s: only where used)

    return Rotation.from_matrix(R).as_quat()


def R_from_quat_xyzw(q: np.ndarray) -> np.ndarray:
    """Rotation matrix from a quaternion in (x, y, z, w) order."""
    from scipy.spatial.transform import Rotation  # (~0.2 s: only where used)

    return Rotation.from_quat(np.asarray(q, dtype=float)).as_matrix()


def R_from_euler_deg(xyz_deg: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rotation from extrinsic x-y-z Euler angles in degrees (roll, pitch, yaw)."""
    from scipy.spatial.transform import Rotation  # (~0.2 s: only where used)

    return Rotation.from_euler("xyz", np.asarray(xyz_deg, dtype=float), degrees=True).as_matrix()


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """T_world_cam of an OpenCV camera (x right, y down, z forward) at `eye` facing `target`."""
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, dtype=float)
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-8:  # looking along `up`: pick any perpendicular
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_T(np.stack([x, y, z], axis=1), eye)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniformly distributed rotation matrix (Haar measure)."""
    from scipy.spatial.transform import Rotation  # (~0.2 s: only where used)

    q = rng.normal(size=4)
    return Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
