"""BOP files (bop19 layout) with the datagen part extension: every writer and reader of
them, in pairs as bop_toolkit's inout.py keeps them (SceneFilesWriter / load_scene_camera,
load_scene_gt, load_scene_gt_info; write_models / load_models_info).

Per scene `<root>/<split>/<scene:06d>/`: rgb/, depth/ (uint16, mm = value x depth_scale),
mask/ (amodal, object rendered alone), mask_visib/, scene_camera.json, scene_gt.json,
scene_gt_info.json; extension: scene_gt_parts.json (part poses). See docs/formats.md.
The readers check what they return and raise `InputError` naming the file, the image and
the entry.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from datagen.errors import InputError
from datagen.io.images import write_png
from datagen.io.values import (
    check_instances,
    checked_pose,
    image_keys,
    json_object,
    numbers,
    strict_int,
)
from datagen.paths import atomic_write_bytes, atomic_write_text

if TYPE_CHECKING:  # annotations only: the readers load without the label and spec modules
    from datagen.labels.instances import InstanceLabel
    from datagen.labels.records import FrameRecord
    from datagen.masks import CropMask
    from datagen.specs.load import ObjectModel


def scene_dir(root: Path, split: str, scene_id: int) -> Path:
    return Path(root) / split / f"{scene_id:06d}"


def frame_paths(split: str, scene_id: int, im_id: int, rgb_ext: str = "png") -> dict[str, str]:
    """Paths (relative to the dataset root) of one frame's per-image files."""
    base = f"{split}/{scene_id:06d}"
    return {"rgb": f"{base}/rgb/{im_id:06d}.{rgb_ext}", "depth": f"{base}/depth/{im_id:06d}.png",
            "part_label": f"{base}/part_label/{im_id:06d}.png",
            "affordance_label": f"{base}/affordance_label/{im_id:06d}.png"}


def _mask255(m: CropMask) -> np.ndarray:
    """A BOP mask image (uint8, 255 = object)."""
    img = np.zeros(m.shape, np.uint8)
    m.paint(img, 255)
    return img


def write_masks(root: Path, split: str, scene_id: int, im_id: int,
                labels: Sequence[InstanceLabel], png: Callable = write_png,
                visib: Sequence[CropMask] | None = None) -> None:
    """mask/ (the in-image part of the whole silhouette; the visible mask when the amodal
    extent is unknown) and mask_visib/ (the exact visible mask, or `visib[k]`: BOP's depth
    rule) of one frame. `png` writes one image (e.g. `BackgroundWriter.png`)."""
    sd = scene_dir(root, split, scene_id)
    for gt, lab in enumerate(labels):
        seen = _mask255(lab.mask if visib is None else visib[gt])
        amodal = _mask255(lab.amodal.mask) if lab.amodal is not None else seen
        png(sd / "mask" / f"{im_id:06d}_{gt:06d}.png", amodal)
        png(sd / "mask_visib" / f"{im_id:06d}_{gt:06d}.png", seen)


def _R_t_mm(T: list[list[float]]) -> tuple[list[float], list[float]]:
    A = np.asarray(T)
    return [float(x) for x in A[:3, :3].reshape(9)], [float(x) * 1000.0 for x in A[:3, 3]]


SCENE_FILES = ("scene_camera", "scene_gt", "scene_gt_info", "scene_gt_parts")


def save_scene_file(sd: Path, name: str, by_image: dict) -> Path:
    """`<sd>/<name>.json` (scene_camera, scene_gt, scene_gt_info, scene_gt_parts): the
    entries keyed by image id, in image order; the pair of load_scene_camera and the other
    loaders below."""
    data = {str(k): v for k, v in sorted(by_image.items(), key=lambda kv: int(kv[0]))}
    p = Path(sd) / f"{name}.json"
    atomic_write_text(p, json.dumps(data, indent=1, sort_keys=True))
    return p


def save_models_info(root: Path, info: dict, folders: Sequence[str] = ("models",)
                     ) -> list[Path]:
    """models_info.json (entries keyed by object id) in each of `folders`; the pair of
    load_models_info."""
    text = json.dumps({str(k): v for k, v in sorted(info.items(), key=lambda kv: int(kv[0]))},
                      indent=1, sort_keys=True)
    paths = [Path(root) / f / "models_info.json" for f in folders]
    for p in paths:
        atomic_write_text(p, text)
    return paths


class SceneFilesWriter:
    """The scene files `names` for records that arrive grouped by scene (item order): each
    scene is written when the next one starts, so memory holds one scene at a time."""

    def __init__(self, root: Path, split: str, names: Sequence[str] = SCENE_FILES,
                 with_targets: bool = False) -> None:
        self.root, self.split, self.names = Path(root), split, tuple(names)
        #: test_targets_bop19.json entries, when asked for (render --bop-targets)
        self.targets: list[dict] | None = [] if with_targets else None
        self.scene: int | None = None
        self.done: set[int] = set()
        self.data: dict[str, dict] = {}
        self.written: list[Path] = []

    def add(self, r: FrameRecord) -> None:
        sid = r["scene_id"]
        if sid != self.scene:
            self._flush()
            if sid in self.done:
                raise RuntimeError(f"records of scene {sid} are not consecutive")
            self.scene = sid
            self.data = {n: {} for n in SCENE_FILES}
        if self.targets is not None:
            self.targets += targets([r])
        k = str(r["im_id"])
        cam = {"cam_K": r["cam_K"], "depth_scale": r["depth_scale"]}
        if "T_cam_world" in r:
            R, t = _R_t_mm(r["T_cam_world"])
            cam.update(cam_R_w2c=R, cam_t_w2c=t)
        gt, info, parts = [], [], []
        for inst in r["instances"]:
            R, t = _R_t_mm(inst["T_cam_obj"])
            gt.append({"cam_R_m2c": R, "cam_t_m2c": t, "obj_id": inst["obj_id"]})
            seen = inst.get("bop_visib") or inst  # BOP's depth rule, when asked for
            info.append({"bbox_obj": seen["bbox_obj"], "bbox_visib": seen["bbox_visib"],
                         "px_count_all": inst["px_count_all"],
                         "px_count_valid": inst["px_count_valid"],
                         "px_count_visib": seen["px_count_visib"],
                         "visib_fract": seen["visib_fract"] or 0.0})
            plist = []
            for p in inst["parts"]:
                R, t = _R_t_mm(p["T_cam_part"])
                plist.append({"part_id": p["part_id"], "affordance_id": p["affordance_id"],
                              "cam_R_m2c": R, "cam_t_m2c": t,
                              "px_count_all": p["px_count_all"],
                              "px_count_visib": p["px_count_visib"],
                              "visib_fract": p["visib_fract"] or 0.0})
            parts.append({"obj_id": inst["obj_id"], "parts": plist})
        for name, value in (("scene_camera", cam), ("scene_gt", gt), ("scene_gt_info", info),
                            ("scene_gt_parts", parts)):
            self.data[name][k] = value

    def _flush(self) -> None:
        if self.scene is None:
            return
        sd = scene_dir(self.root, self.split, self.scene)
        for name in self.names:
            self.written.append(save_scene_file(sd, name, self.data[name]))
        self.done.add(self.scene)
        self.scene = None

    def close(self) -> list[Path]:
        self._flush()
        if self.targets is not None:
            p = self.root / "test_targets_bop19.json"
            atomic_write_text(p, json.dumps(self.targets, indent=1))
            self.written.append(p)
        return self.written


# -- the dataset files bop_toolkit needs beside the scenes ----------------------------------
def models_info_entry(model: ObjectModel) -> dict:
    """models_info.json's entry of one object, in mm as BOP: the diameter (largest distance
    between two vertices), the axis-aligned bounds (min_*, size_*) and the spec's symmetries."""
    from datagen.geometry.mesh import diameter as mesh_diameter

    v = np.asarray(model.mesh.vertices, np.float64) * 1000.0
    diameter = mesh_diameter(model.mesh) * 1000.0
    lo, hi = v.min(0), v.max(0)
    info: dict = {"diameter": diameter,
                  **{f"min_{a}": float(lo[k]) for k, a in enumerate("xyz")},
                  **{f"size_{a}": float(hi[k] - lo[k]) for k, a in enumerate("xyz")}}
    sym = model.spec.symmetry
    if sym.type == "discrete":
        info["symmetries_discrete"] = [list(map(float, t)) for t in sym.transforms]
    elif sym.type == "continuous":
        info["symmetries_continuous"] = [{"axis": list(map(float, sym.axis or ())),
                                          "offset": list(map(float, sym.offset))}]
    return info


def write_models(root: Path, models: Sequence[ObjectModel]) -> list[Path]:
    """models/obj_NNNNNN.ply (binary, mm, with vertex normals: the object frame of the
    poses in scene_gt.json) and models/models_info.json, as bop_toolkit's
    dataset_params.get_model_params finds them; the same in models_eval/ (BOP's evaluation
    models, which eval_calc_errors.py and vis_*.py read: here the labelling meshes
    themselves, so scores use the exact surfaces the labels come from)."""
    import trimesh

    written = []
    info = {}
    for m in sorted({m.id: m for m in models}.values(), key=lambda m: m.id):
        mesh = trimesh.Trimesh(np.asarray(m.mesh.vertices) * 1000.0, np.asarray(m.mesh.faces),
                               process=False)
        data = trimesh.exchange.ply.export_ply(mesh, encoding="binary", vertex_normal=True)
        for folder in MODEL_FOLDERS:
            p = Path(root) / folder / f"obj_{m.id:06d}.ply"
            atomic_write_bytes(p, data)
            written.append(p)
        info[m.id] = models_info_entry(m)
    return written + save_models_info(root, info, MODEL_FOLDERS)


#: BOP's model folders: models/ (labels, vis) and models_eval/ (bop_toolkit's evaluation)
MODEL_FOLDERS = ("models", "models_eval")


def write_camera(root: Path, K: np.ndarray, width: int, height: int,
                 depth_scale: float) -> Path:
    """camera.json (dataset_params.get_camera_params): the intrinsics every image shares."""
    K = np.asarray(K, np.float64)
    cam = {"cx": float(K[0, 2]), "cy": float(K[1, 2]), "fx": float(K[0, 0]),
           "fy": float(K[1, 1]), "width": int(width), "height": int(height),
           "depth_scale": float(depth_scale)}
    p = Path(root) / "camera.json"
    atomic_write_text(p, json.dumps(cam, indent=1, sort_keys=True))
    return p


#: BOP'19 test targets: instances with at least this visible fraction
TARGET_MIN_VISIB = 0.1


def targets(records: Sequence[FrameRecord]) -> list[dict]:
    """test_targets_bop19.json entries of some frames: per image and object, the number of
    instances at least 10 % visible (scripts/enumerate_test_targets.py)."""
    out = []
    for r in records:
        count: dict[int, int] = {}
        for inst in r["instances"]:
            seen = inst.get("bop_visib") or inst
            if (seen["visib_fract"] or 0.0) >= TARGET_MIN_VISIB:
                count[inst["obj_id"]] = count.get(inst["obj_id"], 0) + 1
        out += [{"im_id": r["im_id"], "inst_count": n, "obj_id": o, "scene_id": r["scene_id"]}
                for o, n in sorted(count.items())]
    return out


# -- reading ---------------------------------------------------------------------------------

def bop_splits(root: Path) -> list[str]:
    """The split folders of a BOP tree: those holding <scene>/scene_gt.json."""
    return sorted({p.parent.parent.name for p in Path(root).glob("*/*/scene_gt.json")})


def is_bop(root: Path) -> bool:
    return bool(bop_splits(root))


@dataclass(frozen=True)
class SceneCamera:
    """One image's entry of scene_camera.json."""

    K: np.ndarray  # 3x3, positive focal lengths
    depth_scale: float  # millimetres per depth unit (BOP's convention)
    T_cam_world: np.ndarray | None  # cam_R_w2c, cam_t_w2c (metres) when both are given


@dataclass(frozen=True)
class GtPose:
    """One entry of scene_gt.json: an object instance and its pose (metres)."""

    obj_id: int
    T_cam_obj: np.ndarray


def load_scene_camera(path: Path) -> dict[int, SceneCamera]:
    """scene_camera.json, by image id. cam_K: 9 finite numbers with positive focal lengths
    (the image size is the caller's to check); depth_scale > 0 (1 when absent)."""
    cams = json_object(path)
    image_keys(cams, path)
    out = {}
    for im, cam in cams.items():
        if not isinstance(cam, dict):
            raise InputError(f"image {im}: expected an object with cam_K", path)
        K = numbers(cam.get("cam_K"), (3, 3), f"image {im}: cam_K", path)
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            raise InputError(f"image {im}: cam_K has no positive focal lengths", path)
        scale = float(numbers(cam.get("depth_scale", 1.0), (), f"image {im}: depth_scale",
                              path))
        if not scale > 0:
            raise InputError(f"image {im}: depth_scale must be > 0, got {scale:g}", path)
        T = None
        if "cam_R_w2c" in cam and "cam_t_w2c" in cam:
            t = numbers(cam["cam_t_w2c"], (3,), f"image {im}: cam_t_w2c", path) / 1000.0
            T = checked_pose(cam["cam_R_w2c"], t, f"{path}: image {im}: cam_R_w2c, cam_t_w2c")
        out[int(im)] = SceneCamera(K, scale, T)
    return out


def _per_image_lists(path: Path, what: str) -> dict[str, list[dict]]:
    """A scene file keyed by image id whose values are lists of objects (scene_gt,
    scene_gt_info)."""
    data = json_object(path)
    image_keys(data, path)
    for im, entries in data.items():
        if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
            raise InputError(f"image {im}: expected a list of {what}", path)
    return data


def load_scene_gt(path: Path) -> dict[int, list[GtPose]]:
    """scene_gt.json, by image id, in file order per image: obj_id an integer, cam_R_m2c a
    rotation, cam_t_m2c in mm (returned in metres)."""
    out = {}
    for im, insts in _per_image_lists(path, "ground-truth objects").items():
        check_instances(len(insts), path)
        poses = []
        for k, g in enumerate(insts):
            oid = strict_int(g.get("obj_id"), f"image {im} gt {k}: obj_id", path)
            where = f"{path}: image {im} gt {k}"
            if "cam_R_m2c" not in g or "cam_t_m2c" not in g:
                raise InputError("needs obj_id, cam_R_m2c and cam_t_m2c", where)
            t = numbers(g["cam_t_m2c"], (3,), "cam_t_m2c", where) / 1000.0
            poses.append(GtPose(oid, checked_pose(g["cam_R_m2c"], t, where)))
        out[int(im)] = poses
    return out


def load_scene_gt_info(path: Path) -> dict[int, list[dict]]:
    """scene_gt_info.json, by image id: per instance its entry, visib_fract (when given) a
    finite number."""
    out = {}
    for im, entries in _per_image_lists(path, "instance entries").items():
        for k, e in enumerate(entries):
            v = e.get("visib_fract", 0.0)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise InputError(f"image {im} gt {k}: visib_fract must be a finite number",
                                 path)
        out[int(im)] = entries
    return out


def load_models_info(path: Path) -> dict[int, dict]:
    """models/models_info.json, by object id (keys: decimal ids; values: objects)."""
    info = json_object(path)
    if not all(isinstance(k, str) and k.isascii() and k.isdigit() and len(k) <= 9
               for k in info):
        raise InputError("models_info.json must be keyed by object ids (digits)", path)
    if not all(isinstance(v, dict) for v in info.values()):
        raise InputError("models_info.json: each object's entry must be an object", path)
    return {int(k): v for k, v in info.items()}
