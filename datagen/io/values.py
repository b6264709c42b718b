"""Checked values read from a user's files: numbers, integers, camera matrices, poses,
PNG images, JSON objects keyed by image ids. Each raises `InputError` naming the file (and
the key) and what is wrong; the readers of every layout share them."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from datagen.errors import InputError
from datagen.geometry.se3 import check_pose, length
from datagen.io.images import image_size
from datagen.limits import MAX_INSTANCES, check_image_size, check_intrinsics
from datagen.paths import read_json

#: rotation orthonormality tolerance for input poses (max |R^T R - I|), see docs/formats.md
POSE_TOL = 1e-4
#: a pose (of an object, of a camera in its world) farther than this from its origin is
#: refused (metres): a unit error or a broken file, not a scene a camera saw
MAX_DISTANCE_M = 1000.0


def read_png(path: Path, what: str, shape: tuple[int, int] | None = None,
             dtype: type | None = None) -> np.ndarray:
    """A PNG as stored (8 or 16 bit); InputError for missing, corrupt or wrong-size files,
    and for a `dtype` other than the one asked for (a depth image must be uint16)."""
    if not path.is_file():
        raise InputError(f"{what} image missing", path)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"{what} image cannot be decoded (corrupt or not an image)", path)
    if img.ndim == 3:
        if dtype is np.uint16:
            raise InputError(f"{what} image has {img.shape[2]} channels; expected one "
                             "16-bit channel", path)
        img = img[..., 0]  # some label PNGs are stored as RGB with equal channels
    if dtype is not None and img.dtype != dtype:
        raise InputError(f"{what} image is {img.dtype}, expected {np.dtype(dtype).name}", path)
    if shape is not None and img.shape != shape:
        raise InputError(f"{what} image is {img.shape[1]}x{img.shape[0]}, the colour image is "
                         f"{shape[1]}x{shape[0]}", path)
    return img


def numbers(value: object, shape: tuple[int, ...], what: str, where: str | Path,
            finite: bool = True) -> np.ndarray:
    """`value` as a float array of `shape`, finite unless `finite` is False (numbers only:
    no strings, no booleans); InputError naming `what` otherwise."""
    try:
        a = np.asarray(value)
        if a.dtype.kind not in "iuf" or a.dtype == bool:
            raise ValueError
        a = a.astype(float).reshape(shape)
    except (ValueError, TypeError):
        n = int(np.prod(shape))
        raise InputError(f"{what} must be {'a number' if n == 1 else f'{n} numbers'}",
                         where) from None
    if finite and not np.isfinite(a).all():
        raise InputError(f"{what} holds NaN or infinity", where)
    return a


def strict_int(value: object, what: str, where: str | Path) -> int:
    """An integer that is written as one: not a float (101.5, or 101.0 from JSON), not a
    boolean, not a string."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputError(f"{what} must be an integer, got {value!r}", where)
    return int(value)


def checked_K(value: object, width: int, height: int, where: str | Path) -> np.ndarray:
    """A 3x3 pinhole camera matrix within the documented limits (no skew)."""
    K = numbers(value, (3, 3), "camera matrix", where)
    if not np.allclose(K[2], [0, 0, 1]) or abs(K[1, 0]) > 1e-9 or abs(K[0, 1]) > 1e-6:
        raise InputError(f"camera matrix {K.reshape(-1).tolist()} is not a pinhole matrix "
                         "[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]", where)
    check_intrinsics(K[0, 0], K[1, 1], K[0, 2], K[1, 2], width, height, str(where))
    return K


def checked_pose(R: np.ndarray, t_m: np.ndarray, where: str) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = numbers(R, (3, 3), "rotation", where)
    T[:3, 3] = numbers(t_m, (3,), "translation", where)
    problem = check_pose(T, POSE_TOL)
    if problem is not None:
        raise InputError(problem, where)
    d = length(T[:3, 3])
    if d > MAX_DISTANCE_M:
        raise InputError(f"translation {d:.3g} m from the origin (more "
                         f"than {MAX_DISTANCE_M:g} m: wrong units?)", where)
    return T


def image_wh(path: Path, what: str) -> tuple[int, int]:
    if not path.is_file():
        raise InputError(f"{what} image missing", path)
    size = image_size(path)
    if size is None:
        raise InputError(f"{what} image cannot be decoded (corrupt or not an image)", path)
    return check_image_size(size[0], size[1], str(path), f"{what} image")


def one_colour_image(candidates: Sequence[Path]) -> Path | None:
    """The frame's colour image among the names a layout allows (e.g. NNNNNN.png|jpg|tif),
    None when there is none; two of them is refused (which one was meant is not known)."""
    found = [p for p in candidates if p.is_file()]
    if len(found) > 1:
        raise InputError(f"two colour images for one frame: {found[0].name} and "
                         f"{found[1].name}; keep one", found[0].parent)
    return found[0] if found else None


def check_instances(n: int, where: str | Path) -> None:
    if n > MAX_INSTANCES:
        raise InputError(f"{n} object instances in one frame (at most {MAX_INSTANCES})", where)


def json_object(path: Path) -> dict:
    """A JSON file that must hold an object (not a list or a number)."""
    if not path.is_file():
        raise InputError("file missing", path)
    data = read_json(path)
    if not isinstance(data, dict):
        raise InputError("expected a JSON object", path)
    return data


def image_keys(data: dict, path: Path) -> None:
    """BOP image keys are decimal image ids."""
    for k in data:
        if not (isinstance(k, str) and k.isascii() and k.isdigit() and len(k) <= 9):
            raise InputError(f"key {k[:40]!r} is not an image id (a decimal number)", path)


def read_mat(path: Path, fields: tuple[str, ...] | None = None) -> dict:
    """A MATLAB .mat file (only `fields`, where given); InputError when it cannot be read."""
    from scipy.io import loadmat

    try:
        return loadmat(str(path), variable_names=fields)
    except Exception as e:  # noqa: BLE001 - scipy raises many kinds on a broken file
        raise InputError(f"cannot be read as a MATLAB file ({type(e).__name__}: {e})"[:200],
                         path) from None


def factor_depth(value: object, where: str | Path) -> float:
    """A YCB-Video meta's factor_depth (depth units per metre): one positive number."""
    if value is None:
        raise InputError("missing meta field 'factor_depth'", where)
    raw = np.asarray(value).reshape(-1) if not isinstance(value, str) else np.asarray([value])
    if raw.size != 1:
        raise InputError(f"meta field 'factor_depth' must be one number, it holds {raw.size}",
                         where)
    factor = float(numbers(raw, (1,), "meta field 'factor_depth'", where)[0])
    if not factor > 0:
        raise InputError(f"meta field 'factor_depth' must be > 0, got {factor}", where)
    return factor


def read_points(path: Path) -> np.ndarray:
    """A YCB-Video points.xyz: one point a line, x y z in metres (more columns ignored)."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # (numpy warns of an empty file)
            pts = np.loadtxt(path, ndmin=2)
    except ValueError:
        raise InputError("points.xyz must hold one point a line: x y z (numbers)", path) \
            from None
    if pts.ndim != 2 or pts.shape[0] == 0 or pts.shape[1] < 3:
        raise InputError(f"points.xyz must hold at least one point of 3 coordinates (x y z), "
                         f"got shape {list(pts.shape)}", path)
    if not np.isfinite(pts[:, :3]).all():
        raise InputError("points.xyz holds NaN or infinity", path)
    return pts[:, :3]
