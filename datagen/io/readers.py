"""Readers for datasets with object poses: YCB-Video layout and BOP layout.

A reader lists frames cheaply (`frames()`, in a fixed order) and reads one frame fully
(`read(ref)`), raising `InputError` naming the file and the problem for anything unusable.
Readers are picklable (worker processes rebuild their caches).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from datagen.errors import InputError
from datagen.geometry.se3 import check_pose
from datagen.io.images import image_size

#: rotation orthonormality tolerance for input poses (max |R^T R - I|), see docs/formats.md
POSE_TOL = 1e-4


@dataclass(frozen=True)
class FrameRef:
    """One frame: `key` is how it is named in messages and output paths."""

    key: str  # ycbv: "0048/000001"; bop: "000048/000001"
    scene_id: int
    im_id: int


@dataclass
class ModelRef:
    """The mesh the dataset's poses refer to, for one object key."""

    mesh: Path
    scale: float  # mesh units -> metres


@dataclass
class FrameData:
    ref: FrameRef
    K: np.ndarray  # (3, 3)
    width: int
    height: int
    rgb: str  # colour image, relative to the dataset root
    depth_m: np.ndarray | None  # (H, W) float32 metres, 0 = no measurement
    objects: list[str]  # object keys, one per instance
    poses: list[np.ndarray]  # T_cam_obj (4, 4) metres, OpenCV camera frame
    visible: list[np.ndarray]  # the dataset's visible mask of each instance, bool (H, W)
    meta: dict = field(default_factory=dict)  # layout-specific extras (e.g. the raw .mat)


class Reader(Protocol):
    layout: str
    root: Path
    split: str

    def frames(self) -> list[FrameRef]: ...
    def read(self, ref: FrameRef) -> FrameData: ...
    def model(self, key: str) -> ModelRef: ...
    def object_keys(self) -> list[str]: ...


def read_png(path: Path, what: str, shape: tuple[int, int] | None = None) -> np.ndarray:
    """A PNG as stored (8 or 16 bit); InputError for missing, corrupt or wrong-size files."""
    if not path.is_file():
        raise InputError(f"{what} image missing", path)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"{what} image cannot be decoded (corrupt or not an image)", path)
    if img.ndim == 3:  # some label PNGs are stored as RGB with equal channels
        img = img[..., 0]
    if shape is not None and img.shape != shape:
        raise InputError(f"{what} image is {img.shape[1]}x{img.shape[0]}, the colour image is "
                         f"{shape[1]}x{shape[0]}", path)
    return img


def checked_pose(R: np.ndarray, t_m: np.ndarray, where: str) -> np.ndarray:
    T = np.eye(4)
    try:
        T[:3, :3] = np.asarray(R, dtype=float).reshape(3, 3)
        T[:3, 3] = np.asarray(t_m, dtype=float).reshape(3)
    except (ValueError, TypeError):
        raise InputError("pose is not a 3x3 rotation and a 3-vector", where) from None
    problem = check_pose(T, POSE_TOL)
    if problem is not None:
        raise InputError(problem, where)
    return T


def _image_wh(path: Path, what: str) -> tuple[int, int]:
    if not path.is_file():
        raise InputError(f"{what} image missing", path)
    size = image_size(path)
    if size is None:
        raise InputError(f"{what} image cannot be decoded (corrupt or not an image)", path)
    return size


# -- YCB-Video -------------------------------------------------------------------------------

YCBV_MODEL_FILES = ("textured_simple.obj", "textured.obj")


def _ycbv_classes_file(root: Path) -> Path | None:
    for p in (root / "classes.txt", root / "image_sets" / "classes.txt"):
        if p.is_file():
            return p
    return None


def is_ycbv(root: Path) -> bool:
    return (root / "data").is_dir() and _ycbv_classes_file(root) is not None


@dataclass
class YcbvReader:
    """YCB-Video: data/NNNN/NNNNNN-{color,depth,label}.png + -meta.mat, classes.txt,
    models/<class>/textured_simple.obj, image_sets/<split>.txt ("NNNN/NNNNNN" per line)."""

    root: Path
    split: str = ""  # an image_sets/<split>.txt; "" = every frame under data/
    layout: str = "ycbv"
    classes: list[str] = field(init=False)

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        cf = _ycbv_classes_file(self.root)
        if cf is None:
            raise InputError("classes.txt not found (looked in the dataset root and "
                             "image_sets/)", self.root)
        self.classes = [ln.strip() for ln in cf.read_text().splitlines() if ln.strip()]
        if not self.classes:
            raise InputError("classes.txt lists no classes", cf)

    def frames(self) -> list[FrameRef]:
        if self.split:
            p = self.root / "image_sets" / f"{self.split}.txt"
            if not p.is_file():
                have = sorted(q.stem for q in (self.root / "image_sets").glob("*.txt")
                              if q.stem != "classes")
                raise InputError(f"no image set {self.split!r} (have: {', '.join(have) or 'none'})",
                                 p)
            keys = [ln.strip() for ln in p.read_text().splitlines() if ln.strip()]
        else:
            keys = sorted(str(m.relative_to(self.root / "data")).removesuffix("-meta.mat")
                          for m in (self.root / "data").glob("*/*-meta.mat"))
        refs = []
        for k in keys:
            parts = k.split("/")
            try:
                refs.append(FrameRef(k, int(parts[-2]), int(parts[-1])))
            except (ValueError, IndexError):
                raise InputError(f"image set line {k!r} is not of the form NNNN/NNNNNN",
                                 self.root / "image_sets" / f"{self.split}.txt") from None
        if not refs:
            raise InputError("no frames found (data/*/*-meta.mat)", self.root / "data")
        return refs

    def object_keys(self) -> list[str]:
        return list(self.classes)

    def model(self, key: str) -> ModelRef:
        d = self.root / "models" / key
        for name in YCBV_MODEL_FILES:
            if (d / name).is_file():
                return ModelRef(d / name, 1.0)
        raise InputError(f"model missing for class {key!r}: expected "
                         f"{' or '.join(YCBV_MODEL_FILES)}", d)

    def read(self, ref: FrameRef) -> FrameData:
        from scipy.io import loadmat

        base = self.root / "data" / ref.key
        meta_path = Path(f"{base}-meta.mat")
        if not meta_path.is_file():
            raise InputError("meta file missing", meta_path)
        try:
            meta = loadmat(str(meta_path))
        except Exception as e:  # scipy raises several types for broken files
            raise InputError(f"cannot read .mat file: {e}", meta_path) from None
        for key in ("poses", "cls_indexes", "intrinsic_matrix", "factor_depth"):
            if key not in meta:
                raise InputError(f"missing meta field {key!r}", meta_path)
        cls = np.asarray(meta["cls_indexes"]).reshape(-1)
        poses = np.asarray(meta["poses"], dtype=float)
        if poses.ndim == 2:
            poses = poses[:, :, None]
        if poses.shape[:2] != (3, 4) or poses.shape[2] != len(cls):
            raise InputError(f"meta field 'poses' has shape {poses.shape}, expected "
                             f"(3, 4, {len(cls)}) for {len(cls)} cls_indexes", meta_path)
        K = np.asarray(meta["intrinsic_matrix"], dtype=float)
        if K.shape != (3, 3) or not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise InputError("meta field 'intrinsic_matrix' is not a valid 3x3 camera matrix",
                             meta_path)
        factor = float(np.asarray(meta["factor_depth"]).reshape(-1)[0])
        if not factor > 0:
            raise InputError(f"meta field 'factor_depth' must be > 0, got {factor}", meta_path)
        rgb_path = Path(f"{base}-color.png")
        if not rgb_path.is_file() and Path(f"{base}-color.jpg").is_file():
            rgb_path = Path(f"{base}-color.jpg")
        w, h = _image_wh(rgb_path, "colour")
        label = read_png(Path(f"{base}-label.png"), "label", (h, w))
        depth_path = Path(f"{base}-depth.png")
        depth = None
        if depth_path.is_file():
            depth = read_png(depth_path, "depth", (h, w)).astype(np.float32) / factor
        objects, Ts, visible = [], [], []
        for k, c in enumerate(cls):
            ci = int(c)
            if ci != c or not 1 <= ci <= len(self.classes):
                raise InputError(f"cls_indexes[{k}] = {c} is outside classes.txt "
                                 f"(1..{len(self.classes)})", meta_path)
            objects.append(self.classes[ci - 1])
            Ts.append(checked_pose(poses[:, :3, k], poses[:, 3, k],
                                   f"{meta_path}: poses[:, :, {k}]"))
            visible.append(label == ci)
        return FrameData(ref, K, w, h, str(rgb_path.relative_to(self.root)), depth, objects, Ts,
                         visible, {"mat": meta, "cls_indexes": [int(c) for c in cls]})


# -- BOP -------------------------------------------------------------------------------------

def bop_splits(root: Path) -> list[str]:
    return sorted({p.parent.parent.name for p in root.glob("*/*/scene_gt.json")})


def is_bop(root: Path) -> bool:
    return bool(bop_splits(root))


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise InputError("file missing", path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise InputError(f"invalid JSON: {e}", path) from None
    if not isinstance(data, dict):
        raise InputError("expected a JSON object", path)
    return data


@dataclass
class BopReader:
    """BOP: <split>/<scene>/{scene_camera,scene_gt}.json, rgb|gray/, depth/, mask_visib/;
    models/obj_NNNNNN.ply in mm and models/models_info.json."""

    root: Path
    split: str = ""
    layout: str = "bop"
    _scene_cache: dict = field(init=False, default_factory=dict, repr=False)
    _known_ids: set[int] = field(init=False, default_factory=set)
    ids_in_gt: dict[int, Path] = field(init=False, default_factory=dict)  # id -> first file

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        splits = bop_splits(self.root)
        if not self.split:
            if len(splits) > 1:
                raise InputError(f"several BOP splits ({', '.join(splits)}): choose one with "
                                 "--split", self.root)
            self.split = splits[0]
        elif self.split not in splits:
            raise InputError(f"no BOP split {self.split!r} (have: {', '.join(splits)})",
                             self.root)
        info = _read_json(self.root / "models" / "models_info.json")
        try:
            self._known_ids = {int(k) for k in info}
        except ValueError:
            raise InputError("models_info.json keys must be object ids",
                             self.root / "models" / "models_info.json") from None

    def _scene(self, scene_id: int) -> tuple[dict, dict]:
        if scene_id not in self._scene_cache:
            sd = self.root / self.split / f"{scene_id:06d}"
            self._scene_cache = {scene_id: (_read_json(sd / "scene_camera.json"),
                                            _read_json(sd / "scene_gt.json"))}
        return self._scene_cache[scene_id]

    def frames(self) -> list[FrameRef]:
        refs = []
        for sd in sorted((self.root / self.split).glob("*/scene_gt.json")):
            try:
                sid = int(sd.parent.name)
            except ValueError:
                continue
            gt = _read_json(sd)
            for insts in gt.values():
                for g in insts:
                    if isinstance(g, dict) and isinstance(g.get("obj_id"), int):
                        self.ids_in_gt.setdefault(g["obj_id"], sd)
            for im in sorted(gt, key=int):
                refs.append(FrameRef(f"{sid:06d}/{int(im):06d}", sid, int(im)))
        if not refs:
            raise InputError("no frames in any scene_gt.json", self.root / self.split)
        return refs

    def object_keys(self) -> list[str]:
        return [str(i) for i in sorted(self._known_ids)]

    def model(self, key: str) -> ModelRef:
        oid = int(key)
        p = self.root / "models" / f"obj_{oid:06d}.ply"
        if oid not in self._known_ids:
            raise InputError(f"unknown BOP obj_id {oid}: not in models_info.json",
                             self.root / "models" / "models_info.json")
        if not p.is_file():
            raise InputError(f"model missing for obj_id {oid}", p)
        return ModelRef(p, 0.001)

    def read(self, ref: FrameRef) -> FrameData:
        sd = self.root / self.split / f"{ref.scene_id:06d}"
        cams, gts = self._scene(ref.scene_id)
        k = str(ref.im_id)
        if k not in cams:
            raise InputError(f"image {ref.im_id} missing from scene_camera.json",
                             sd / "scene_camera.json")
        cam = cams[k]
        try:
            K = np.asarray(cam["cam_K"], dtype=float).reshape(3, 3)
            depth_scale = float(cam.get("depth_scale", 1.0))
        except (KeyError, ValueError, TypeError):
            raise InputError(f"image {ref.im_id}: cam_K must be 9 numbers",
                             sd / "scene_camera.json") from None
        rgb = None
        for sub in ("rgb", "gray"):
            for ext in ("png", "jpg", "tif"):
                p = sd / sub / f"{ref.im_id:06d}.{ext}"
                if p.is_file():
                    rgb = p
                    break
            if rgb is not None:
                break
        if rgb is None:
            raise InputError(f"colour image missing (rgb/ or gray/ {ref.im_id:06d}.png|jpg|tif)",
                             sd)
        w, h = _image_wh(rgb, "colour")
        depth = None
        dp = sd / "depth" / f"{ref.im_id:06d}.png"
        if dp.is_file():
            depth = read_png(dp, "depth", (h, w)).astype(np.float32) * (depth_scale / 1000.0)
        objects, Ts, visible = [], [], []
        for gi, g in enumerate(gts.get(k, [])):
            where = f"{sd / 'scene_gt.json'}: image {ref.im_id} gt {gi}"
            try:
                oid = int(g["obj_id"])
                R, t = g["cam_R_m2c"], np.asarray(g["cam_t_m2c"], dtype=float) / 1000.0
            except (KeyError, ValueError, TypeError):
                raise InputError("needs obj_id, cam_R_m2c and cam_t_m2c", where) from None
            if oid not in self._known_ids:
                raise InputError(f"unknown BOP obj_id {oid}: not in models_info.json", where)
            objects.append(str(oid))
            Ts.append(checked_pose(R, t, where))
            mp = sd / "mask_visib" / f"{ref.im_id:06d}_{gi:06d}.png"
            if not mp.is_file():
                raise InputError("mask_visib image missing (parts are cut by the dataset's "
                                 "visible masks; bop_toolkit's calc_gt_masks.py makes them)", mp)
            visible.append(read_png(mp, "mask_visib", (h, w)) > 0)
        return FrameData(ref, K, w, h, str(rgb.relative_to(self.root)), depth, objects, Ts,
                         visible, {"depth_scale": depth_scale})


def open_reader(root: Path, layout: str = "auto", split: str = "") -> Reader:
    root = Path(root)
    if not root.is_dir():
        raise InputError("dataset folder not found", root)
    if layout == "auto":
        if is_ycbv(root):
            layout = "ycbv"
        elif is_bop(root):
            layout = "bop"
        else:
            raise InputError("not a YCB-Video dataset (expected data/NNNN/NNNNNN-meta.mat and "
                             "classes.txt) nor a BOP dataset (expected "
                             "<split>/<scene>/scene_gt.json and models/)", root)
    if layout == "ycbv":
        if not (root / "data").is_dir():
            raise InputError("not a YCB-Video dataset: no data/ folder", root)
        return YcbvReader(root, split)
    if layout == "bop":
        if not is_bop(root):
            raise InputError("not a BOP dataset: no <split>/<scene>/scene_gt.json", root)
        return BopReader(root, split)
    raise InputError(f"unknown layout {layout!r} (auto, ycbv or bop)")
