"""An RGB-D capture on disk (docs/formats.md#rgb-d-captures):

    CAPTURE/rgb/NNNNNN.png|jpg       colour frames, in frame order
    CAPTURE/depth/NNNNNN.png         uint16 depth, metres = value x depth_scale, 0 = none
    CAPTURE/camera.json              {"K": 3x3, "width", "height", "depth_scale"}
    CAPTURE/trajectory.txt           optional: camera-to-world per frame, TUM format
    CAPTURE/models/<name>/...        optional: a YCB-Video-style models folder

or a BOP scene folder (scene_camera.json, rgb/, depth/; depth_scale there is mm per unit and
cam_R_w2c / cam_t_w2c, when present, give the trajectory), or a YCB-Video video folder
(`data/NNNN/`: NNNNNN-color.png, NNNNNN-depth.png, NNNNNN-meta.mat with intrinsic_matrix,
factor_depth and rotation_translation_matrix, world to camera, which gives the trajectory;
the dataset's models/ two levels up).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from datagen.errors import InputError
from datagen.geometry.se3 import inv_T, length, make_T
from datagen.io.images import image_size
from datagen.io.values import MAX_DISTANCE_M, checked_pose, factor_depth, numbers, read_mat
from datagen.limits import check_image_size
from datagen.paths import atomic_write_text, read_json, read_text

IMAGE_EXT = (".png", ".jpg", ".jpeg")


@dataclass
class Capture:
    root: Path
    rgb: list[Path]
    depth: list[Path]
    K: np.ndarray  # (3, 3) pixels
    width: int
    height: int
    depth_scale: float  # metres per depth unit
    trajectory: list[np.ndarray] | None  # T_world_cam per frame, metres
    models_dir: Path | None  # CAPTURE/models when present
    layout: str  # "capture", "bop" or "ycbv"

    def __len__(self) -> int:
        return len(self.rgb)

    def frame_id(self, i: int) -> int:
        """Frame i's number in its file name (rgb/000017.png, 000017-color.png: 17)."""
        return int(self.rgb[i].stem.split("-")[0])

    def read_depth(self, i: int) -> np.ndarray:
        """Frame i's depth in metres (float32, 0 = no measurement)."""
        import cv2

        d = cv2.imread(str(self.depth[i]), cv2.IMREAD_UNCHANGED)
        if d is None or d.ndim != 2 or d.dtype != np.uint16:
            raise InputError("depth image is not a single-channel uint16 PNG", self.depth[i])
        if d.shape != (self.height, self.width):
            raise InputError(f"depth image is {d.shape[1]}x{d.shape[0]}, the camera says "
                             f"{self.width}x{self.height}", self.depth[i])
        return d.astype(np.float32) * np.float32(self.depth_scale)

    def read_rgb(self, i: int) -> np.ndarray:
        """Frame i's colour image, RGB uint8."""
        import cv2

        img = cv2.imread(str(self.rgb[i]), cv2.IMREAD_COLOR)
        if img is None:
            raise InputError("colour image cannot be read", self.rgb[i])
        if img.shape[:2] != (self.height, self.width):
            raise InputError(f"colour image is {img.shape[1]}x{img.shape[0]}, the camera "
                             f"says {self.width}x{self.height}", self.rgb[i])
        return np.ascontiguousarray(img[..., ::-1])


def _frames(folder: Path, exts: tuple[str, ...], what: str) -> dict[str, Path]:
    if not folder.is_dir():
        raise InputError(f"no {what} folder", folder)
    out: dict[str, Path] = {}
    seen: dict[int, Path] = {}
    for p in sorted(folder.iterdir()):
        if p.suffix.lower() in exts and p.stem.isascii() and p.stem.isdigit():
            if int(p.stem) in seen:  # 000001.png and 1.png, or 000001.png and .jpg
                raise InputError(f"two {what} files for frame {int(p.stem)}: "
                                 f"{seen[int(p.stem)].name} and {p.name}", folder)
            seen[int(p.stem)] = p
            out[p.stem] = p
    if not out:
        raise InputError(f"no {what} frames (NNNNNN{'|'.join(exts)})", folder)
    return out


def _paired(root: Path) -> tuple[list[Path], list[Path]]:
    rgb = _frames(root / "rgb", IMAGE_EXT, "rgb")
    depth = _frames(root / "depth", (".png",), "depth")
    if set(rgb) != set(depth):
        only = sorted(set(rgb) ^ set(depth))[:3]
        raise InputError(f"rgb/ and depth/ hold different frames (e.g. {', '.join(only)})",
                         root)
    keys = sorted(rgb, key=int)
    return [rgb[k] for k in keys], [depth[k] for k in keys]


def read_tum(path: Path, n: int) -> list[np.ndarray]:
    """A TUM trajectory (`t tx ty tz qx qy qz qw` per line, camera-to-world; `#` comments)
    with at least `n` poses; the first `n` are used, in order."""
    poses = []
    for k, line in enumerate(read_text(path, "trajectory").splitlines()):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            v = [float(x) for x in line.split()]
        except ValueError:
            raise InputError(f"line {k + 1}: expected 8 numbers (t tx ty tz qx qy qz qw)",
                             path) from None
        if len(v) != 8 or not np.all(np.isfinite(v)):
            raise InputError(f"line {k + 1}: expected 8 finite numbers (t tx ty tz qx qy qz "
                             "qw)", path)
        if length(v[1:4]) > MAX_DISTANCE_M:
            raise InputError(f"line {k + 1}: the camera is {length(v[1:4]):.3g} m from "
                             f"the origin (more than {MAX_DISTANCE_M:g} m: wrong units?)", path)
        q = np.asarray(v[4:8])
        if abs(np.linalg.norm(q) - 1.0) > 1e-3:
            raise InputError(f"line {k + 1}: the quaternion (qx qy qz qw) is not of unit "
                             f"length ({np.linalg.norm(q):.4f})", path)
        poses.append(make_T(Rotation.from_quat(q).as_matrix(), np.asarray(v[1:4])))
    if len(poses) < n:
        raise InputError(f"the trajectory has {len(poses)} poses for {n} frames: one "
                         "camera-to-world pose per frame is needed", path)
    return poses[:n]


def tum_lines(poses: list[np.ndarray]) -> str:
    """A TUM trajectory of camera-to-world poses (time = the frame index)."""
    lines = ["# timestamp tx ty tz qx qy qz qw (camera-to-world, metres)"]
    for i, T in enumerate(poses):
        q = Rotation.from_matrix(np.asarray(T)[:3, :3]).as_quat()
        t = np.asarray(T)[:3, 3]
        lines.append(" ".join(f"{x:.9g}" for x in (i, *t, *q)))
    return "\n".join(lines) + "\n"


def write_camera_json(root: Path, K: np.ndarray, width: int, height: int,
                      depth_scale: float) -> None:
    import json

    atomic_write_text(Path(root) / "camera.json", json.dumps(
        {"K": np.asarray(K, float).tolist(), "width": int(width), "height": int(height),
         "depth_scale": float(depth_scale)}, indent=1))


def _check_camera(K: np.ndarray, w: int, h: int, image: Path, where: Path) -> None:
    from datagen.io.readers import checked_K

    try:
        check_image_size(w, h, what="camera.json width x height")
        checked_K(K, w, h, where)  # a pinhole matrix: no skew, last row [0, 0, 1]
    except InputError as e:
        raise InputError(e.problem, where) from None
    size = image_size(image)
    if size is None:
        raise InputError("colour image cannot be read", image)
    iw, ih = size
    if (iw, ih) != (w, h):
        raise InputError(f"the intrinsics are for {w}x{h} images but {image.name} is "
                         f"{iw}x{ih}", where)


def read_capture(root: Path) -> Capture:
    root = Path(root)
    if not root.is_dir():
        raise InputError("capture folder not found", root)
    if (root / "scene_camera.json").is_file():
        return _read_bop_scene(root)
    if any(root.glob("*-meta.mat")):
        return _read_ycbv_video(root)
    cam_path = root / "camera.json"
    if not cam_path.is_file():
        raise InputError("not a capture: no camera.json (nor a BOP scene_camera.json, nor "
                         "YCB-Video NNNNNN-meta.mat files)", root)
    cam = read_json(cam_path)
    if not isinstance(cam, dict):
        raise InputError("expected a JSON object", cam_path)
    try:
        K = np.asarray(cam["K"], float).reshape(3, 3)
        w, h = check_image_size(cam["width"], cam["height"], str(cam_path),
                                "camera.json width x height")
        scale = float(cam["depth_scale"])
    except (KeyError, ValueError, TypeError):
        raise InputError('needs "K" (3x3), "width", "height" and "depth_scale" (metres per '
                         "depth unit)", cam_path) from None
    if not (np.all(np.isfinite(K)) and 0 < scale < 1):
        raise InputError("K must be finite and depth_scale in (0, 1) metres per unit (e.g. "
                         "0.001 for millimetre depth)", cam_path)
    rgb, depth = _paired(root)
    _check_camera(K, w, h, rgb[0], cam_path)
    traj = read_tum(root / "trajectory.txt", len(rgb)) \
        if (root / "trajectory.txt").is_file() else None
    models = root / "models" if (root / "models").is_dir() else None
    return Capture(root, rgb, depth, K, w, h, scale, traj, models, "capture")


def _read_bop_scene(root: Path) -> Capture:
    from datagen.io.bop import load_scene_camera

    path = root / "scene_camera.json"
    cams = load_scene_camera(path)
    if not cams:
        raise InputError("expected an object keyed by image ids", path)
    rgb, depth = _paired(root)
    ids = [int(p.stem) for p in rgb]
    missing = [i for i in ids if i not in cams]
    if missing:
        raise InputError(f"image {missing[0]} has no entry", path)
    first = cams[ids[0]]
    K, scale = first.K, first.depth_scale / 1000.0
    size = image_size(rgb[0])
    if size is None:
        raise InputError("colour image cannot be read", rgb[0])
    w, h = size
    _check_camera(K, w, h, rgb[0], path)
    for i in ids:
        if not np.allclose(cams[i].K, K):
            raise InputError(f"image {i}: cam_K differs from image {ids[0]}'s (one camera "
                             "per capture)", path)
    traj = None
    if all(cams[i].T_cam_world is not None for i in ids):
        traj = [inv_T(cams[i].T_cam_world) for i in ids]  # type: ignore[arg-type]
    # (a BOP dataset's models/ holds obj_*.ply, not spec meshes: --models names those)
    return Capture(root, rgb, depth, K, w, h, scale, traj, None, "bop")


def _read_ycbv_video(root: Path) -> Capture:
    metas: dict[str, Path] = {}
    for p in sorted(root.glob("*-meta.mat")):
        stem = p.name[:-len("-meta.mat")]
        if not (stem.isascii() and stem.isdigit()):
            continue
        twin = next((k for k in metas if int(k) == int(stem)), None)
        if twin is not None:  # 000001-meta.mat and 1-meta.mat: one frame, two files
            raise InputError(f"two meta files for frame {int(stem)}: {twin}-meta.mat and "
                             f"{p.name}", root)
        metas[stem] = p
    keys = sorted(metas, key=int)
    rgb = [root / f"{k}-color.png" for k in keys]
    depth = [root / f"{k}-depth.png" for k in keys]
    for p in (*rgb, *depth):
        if not p.is_file():
            raise InputError(f"{p.name} is missing: a YCB-Video frame needs -color.png, "
                             "-depth.png and -meta.mat", root)
    K0, scale0, traj = None, None, []
    for k in keys:
        meta = read_mat(metas[k])
        K = numbers(meta.get("intrinsic_matrix"), (3, 3), "intrinsic_matrix", metas[k])
        factor = factor_depth(meta.get("factor_depth"), metas[k])
        Rt = numbers(meta.get("rotation_translation_matrix"), (3, 4),
                     "rotation_translation_matrix", metas[k])
        if not factor > 1:
            raise InputError("factor_depth must be > 1 (depth units per metre)", metas[k])
        if K0 is None:
            K0, scale0 = K, 1.0 / factor
        elif not np.allclose(K, K0) or abs(1.0 / factor - (scale0 or 0.0)) > 1e-12:
            raise InputError(f"frame {k}: intrinsics or factor_depth differ from frame "
                             f"{keys[0]}'s (one camera per capture)", metas[k])
        # a rigid world-to-camera transform, as the BOP scene reader checks cam_R_w2c
        T_cw = checked_pose(Rt[:, :3], Rt[:, 3], f"{metas[k]}: rotation_translation_matrix")
        traj.append(inv_T(T_cw))
    assert K0 is not None and scale0 is not None
    size = image_size(rgb[0])
    if size is None:
        raise InputError("colour image cannot be read", rgb[0])
    w, h = size
    _check_camera(K0, w, h, rgb[0], metas[keys[0]])
    models = root.parent.parent / "models"
    return Capture(root, rgb, depth, K0, w, h, scale0, traj,
                   models if models.is_dir() else None, "ycbv")
