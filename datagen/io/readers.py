"""Readers for datasets with object poses: YCB-Video layout and BOP layout.

A reader lists frames cheaply (`frames()`, in a fixed order) and reads one frame fully
(`read(ref)`), raising `InputError` naming the file and the problem for anything unusable.
Readers are picklable (worker processes rebuild their caches).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from datagen.errors import InputError
from datagen.io.bop import (
    GtPose,
    SceneCamera,
    bop_splits,
    is_bop,
    load_models_info,
    load_scene_camera,
    load_scene_gt,
)
from datagen.io.values import (  # noqa: F401 - re-exported: the readers' value checks
    POSE_TOL,
    check_instances,
    checked_K,
    checked_pose,
    factor_depth,
    image_wh,
    numbers,
    one_colour_image,
    read_mat,
    read_png,
    strict_int,
)
from datagen.limits import check_name
from datagen.paths import decimal, inside, read_text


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

    def digest(self, depth: bool = False) -> str:
        """Of what labels are made from: size, colour path, camera, objects, poses, visible
        masks (and the depth, with `depth`). --resume redoes a frame whose digest changed."""
        import hashlib

        h = hashlib.sha256(f"{self.width}x{self.height}:{self.rgb}:"
                           f"{','.join(self.objects)}".encode())
        h.update(np.ascontiguousarray(self.K, np.float64).tobytes())
        for T in self.poses:
            h.update(np.ascontiguousarray(T, np.float64).tobytes())
        for v in self.visible:
            h.update(np.packbits(np.asarray(v, bool)).tobytes())
        if depth and self.depth_m is not None:
            h.update(np.ascontiguousarray(self.depth_m, np.float32).tobytes())
        return h.hexdigest()[:16]


class Reader(Protocol):
    layout: str
    root: Path
    split: str

    def frames(self) -> list[FrameRef]: ...
    def read(self, ref: FrameRef) -> FrameData: ...
    def model(self, key: str) -> ModelRef: ...
    def object_keys(self) -> list[str]: ...


# -- YCB-Video -------------------------------------------------------------------------------

YCBV_MODEL_FILES = ("textured_simple.obj", "textured.obj")
#: a frame key: NNNN/NNNNNN (a video frame of data/, as image_sets lines write it; also
#: written data/NNNN/NNNNNN) or data_syn/NNNNNN (a synthetic frame, as DenseFusion's lists)
YCBV_KEY = re.compile(r"(?:data/)?(\d{4})/(\d{6})", re.ASCII)
YCBV_SYN_KEY = re.compile(r"data_syn/(\d{6})", re.ASCII)
#: --split value for every frame of data_syn/ (80,000 synthetic frames in YCB-Video)
SYN_SPLIT = "syn"
SYN_SCENE = -1  # scene_id of a data_syn frame (it belongs to no video)


def ycbv_stem(ref: FrameRef) -> str:
    """A frame's files, relative to the dataset root, without the -color.png etc. suffix:
    data/0048/000001 or data_syn/000001."""
    return ref.key if ref.scene_id == SYN_SCENE else f"data/{ref.key}"


def _ycbv_ref(key: str) -> FrameRef | None:
    m = YCBV_KEY.fullmatch(key)
    if m is not None:
        return FrameRef(f"{m[1]}/{m[2]}", int(m[1]), int(m[2]))
    m = YCBV_SYN_KEY.fullmatch(key)
    if m is not None:
        return FrameRef(f"data_syn/{m[1]}", SYN_SCENE, int(m[1]))
    return None


def _ycbv_classes_file(root: Path) -> Path | None:
    for p in (root / "classes.txt", root / "image_sets" / "classes.txt"):
        if p.is_file():
            return p
    return None


def is_ycbv(root: Path) -> bool:
    return ((root / "data").is_dir() or (root / "data_syn").is_dir()) and \
        _ycbv_classes_file(root) is not None


@dataclass
class YcbvReader:
    """YCB-Video: data/NNNN/NNNNNN-{color,depth,label}.png + -meta.mat, data_syn/NNNNNN-*
    (synthetic frames), classes.txt, models/<class>/textured_simple.obj,
    image_sets/<split>.txt (a frame key per line)."""

    root: Path
    #: an image_sets/<split>.txt (train, val, trainval, keyframe, ...); "syn" = every frame
    #: under data_syn/; "" = every frame under data/
    split: str = ""
    layout: str = "ycbv"
    classes: list[str] = field(init=False)
    #: the -meta.mat fields read (None: every field). Labels need four; leaving out
    #: `vertmap` (480x640x3 floats, compressed) makes a frame's read ~4x faster.
    mat_fields: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        cf = _ycbv_classes_file(self.root)
        if cf is None:
            raise InputError("classes.txt not found (looked in the dataset root and "
                             "image_sets/)", self.root)
        self.classes = [check_name(ln.strip(), f"class name on line {k + 1}", str(cf))
                        for k, ln in enumerate(read_text(cf, "classes.txt").splitlines())
                        if ln.strip()]
        if not self.classes:
            raise InputError("classes.txt lists no classes", cf)
        if len(set(self.classes)) != len(self.classes):
            raise InputError("classes.txt names a class twice", cf)

    def frames(self) -> list[FrameRef]:
        if self.split == SYN_SPLIT and not (self.root / "image_sets" / f"{SYN_SPLIT}.txt"
                                            ).is_file():
            p = self.root / "data_syn"
            lines = [(0, f"data_syn/{m.name.removesuffix('-meta.mat')}")
                     for m in sorted(p.glob("*-meta.mat"))]
        elif self.split:
            p = self.root / "image_sets" / f"{self.split}.txt"
            if not p.is_file():
                have = sorted(q.stem for q in (self.root / "image_sets").glob("*.txt")
                              if q.stem != "classes")
                raise InputError(f"no image set {self.split!r} (have: "
                                 f"{', '.join([*have, SYN_SPLIT]) or 'none'})", p)
            lines = [(k + 1, ln.strip()) for k, ln in
                     enumerate(read_text(p, "image set").splitlines()) if ln.strip()]
        else:
            p = self.root / "data"
            lines = [(0, str(m.relative_to(p)).removesuffix("-meta.mat"))
                     for m in sorted(p.glob("*/*-meta.mat"))]
        refs = []
        seen: dict[str, int] = {}
        for line, k in lines:
            # a frame key names files in the dataset and in --out: only NNNN/NNNNNN or
            # data_syn/NNNNNN, nothing that could climb out of either folder
            ref = _ycbv_ref(k)
            if ref is None:
                raise InputError(f"line {line}: {k[:80]!r} is not a frame key NNNN/NNNNNN "
                                 "(video/frame) or data_syn/NNNNNN", p)
            if k in seen:  # (it was labelled twice: two COCO images of one file)
                raise InputError(f"line {line}: frame {k} is listed again (first on line "
                                 f"{seen[k]})", p)
            seen[k] = line
            refs.append(ref)
        if not refs:
            where = "data_syn/*-meta.mat" if self.split == SYN_SPLIT else "data/*/*-meta.mat"
            raise InputError(f"no frames found ({where})", p)
        return refs

    def object_keys(self) -> list[str]:
        return list(self.classes)

    def model(self, key: str) -> ModelRef:
        d = inside(self.root / "models", key, "class name", self.root / "classes.txt")
        for name in YCBV_MODEL_FILES:
            if (d / name).is_file():
                return ModelRef(d / name, 1.0)
        raise InputError(f"model missing for class {key!r}: expected "
                         f"{' or '.join(YCBV_MODEL_FILES)}", d)

    def read(self, ref: FrameRef) -> FrameData:
        base = self.root / ycbv_stem(ref)
        meta_path = Path(f"{base}-meta.mat")
        if not meta_path.is_file():
            raise InputError("meta file missing", meta_path)
        # only the fields asked for (not the 480x640x3 vertmap unless --ycbv-compat)
        meta = read_mat(meta_path, self.mat_fields)
        for key in ("poses", "cls_indexes", "intrinsic_matrix", "factor_depth"):
            if key not in meta:
                raise InputError(f"missing meta field {key!r}", meta_path)
        n = np.asarray(meta["cls_indexes"]).size
        check_instances(n, meta_path)
        cls_f = numbers(meta["cls_indexes"], (n,), "meta field 'cls_indexes'", meta_path)
        cls = cls_f.astype(int)
        poses_raw = np.asarray(meta["poses"])
        if poses_raw.ndim == 2:
            poses_raw = poses_raw[:, :, None]
        if poses_raw.shape[:2] != (3, 4) or poses_raw.ndim != 3 or poses_raw.shape[2] != n:
            raise InputError(f"meta field 'poses' has shape {poses_raw.shape}, expected "
                             f"(3, 4, {n}) for {n} cls_indexes", meta_path)
        poses = numbers(poses_raw, poses_raw.shape, "meta field 'poses'", meta_path,
                        finite=False)  # each pose is checked below, by its index
        factor = factor_depth(meta["factor_depth"], meta_path)
        rgb_path = one_colour_image([Path(f"{base}-color.{e}") for e in ("png", "jpg")]) \
            or Path(f"{base}-color.png")
        w, h = image_wh(rgb_path, "colour")
        K = checked_K(meta["intrinsic_matrix"], w, h, f"{meta_path}: intrinsic_matrix")
        label = read_png(Path(f"{base}-label.png"), "label", (h, w))
        depth_path = Path(f"{base}-depth.png")
        depth = None
        if depth_path.is_file():
            depth = read_png(depth_path, "depth", (h, w), np.uint16).astype(np.float32) / factor
        objects, Ts, visible = [], [], []
        for k, (c, ci) in enumerate(zip(cls_f, cls, strict=True)):
            if ci != c or not 1 <= ci <= len(self.classes):
                raise InputError(f"cls_indexes[{k}] = {c:g} is not a class of classes.txt "
                                 f"(1..{len(self.classes)})", meta_path)
            if ci in cls[:k]:
                raise InputError(f"cls_indexes lists class {ci} twice (YCB-Video labels hold "
                                 "one instance per class)", meta_path)
            objects.append(self.classes[ci - 1])
            Ts.append(checked_pose(poses[:, :3, k], poses[:, 3, k],
                                   f"{meta_path}: poses[:, :, {k}]"))
            visible.append(label == ci)
        return FrameData(ref, K, w, h, str(rgb_path.relative_to(self.root)), depth, objects, Ts,
                         visible, {"mat": meta, "cls_indexes": [int(c) for c in cls]})


# -- BOP -------------------------------------------------------------------------------------

@dataclass
class BopReader:
    """BOP: <split>/<scene>/{scene_camera,scene_gt}.json, rgb|gray/, depth/, mask_visib/;
    models/obj_NNNNNN.ply in mm and models/models_info.json (read with io/bop's loaders)."""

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
        self._known_ids = set(load_models_info(self.root / "models" / "models_info.json"))

    def _scene(self, scene_id: int) -> tuple[dict[int, SceneCamera], dict[int, list[GtPose]]]:
        if scene_id not in self._scene_cache:
            sd = self.root / self.split / f"{scene_id:06d}"
            self._scene_cache = {scene_id: (load_scene_camera(sd / "scene_camera.json"),
                                            self._gt(sd / "scene_gt.json"))}
        return self._scene_cache[scene_id]

    def _gt(self, path: Path) -> dict[int, list[GtPose]]:
        gt = load_scene_gt(path)
        for poses in gt.values():
            for g in poses:
                self.ids_in_gt.setdefault(g.obj_id, path)
        return gt

    def frames(self) -> list[FrameRef]:
        refs = []
        for sd in sorted((self.root / self.split).glob("*/scene_gt.json")):
            if decimal(sd.parent.name) is None:
                continue
            sid = int(sd.parent.name)
            gt = self._gt(sd)
            load_scene_camera(sd.parent / "scene_camera.json")  # refused before any output
            for im in sorted(gt):
                refs.append(FrameRef(f"{sid:06d}/{im:06d}", sid, im))
        if not refs:
            raise InputError("no frames in any scene_gt.json", self.root / self.split)
        return refs

    def object_keys(self) -> list[str]:
        return [str(i) for i in sorted(self._known_ids)]

    def model(self, key: str) -> ModelRef:
        oid = int(key)  # keys come from models_info.json / scene_gt.json ids, checked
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
        if ref.im_id not in cams:
            raise InputError(f"image {ref.im_id} missing from scene_camera.json",
                             sd / "scene_camera.json")
        cam = cams[ref.im_id]
        where = f"{sd / 'scene_camera.json'}: image {ref.im_id}"
        rgb = one_colour_image([sd / sub / f"{ref.im_id:06d}.{ext}" for sub in ("rgb", "gray")
                                for ext in ("png", "jpg", "tif")])
        if rgb is None:
            raise InputError(f"colour image missing (rgb/ or gray/ {ref.im_id:06d}.png|jpg|tif)",
                             sd)
        w, h = image_wh(rgb, "colour")
        K = checked_K(cam.K, w, h, f"{where}: cam_K")
        depth = None
        dp = sd / "depth" / f"{ref.im_id:06d}.png"
        if dp.is_file():
            depth = read_png(dp, "depth", (h, w), np.uint16).astype(np.float32) * \
                (cam.depth_scale / 1000.0)
        objects, Ts, visible = [], [], []
        for gi, g in enumerate(gts.get(ref.im_id, [])):
            if g.obj_id not in self._known_ids:
                raise InputError(f"unknown BOP obj_id {g.obj_id}: not in models_info.json",
                                 f"{sd / 'scene_gt.json'}: image {ref.im_id} gt {gi}")
            objects.append(str(g.obj_id))
            Ts.append(g.T_cam_obj)
            mp = sd / "mask_visib" / f"{ref.im_id:06d}_{gi:06d}.png"
            if not mp.is_file():
                raise InputError("mask_visib image missing (parts are cut by the dataset's "
                                 "visible masks; bop_toolkit's calc_gt_masks.py makes them)", mp)
            visible.append(read_png(mp, "mask_visib", (h, w)) > 0)
        return FrameData(ref, K, w, h, str(rgb.relative_to(self.root)), depth, objects, Ts,
                         visible, {"depth_scale": cam.depth_scale})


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
        if not (root / "data").is_dir() and not (root / "data_syn").is_dir():
            raise InputError("not a YCB-Video dataset: no data/ or data_syn/ folder", root)
        return YcbvReader(root, split)
    if layout == "bop":
        if not is_bop(root):
            raise InputError("not a BOP dataset: no <split>/<scene>/scene_gt.json", root)
        return BopReader(root, split)
    raise InputError(f"unknown layout {layout!r} (auto, ycbv or bop)")
