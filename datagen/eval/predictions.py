"""Pose predictions in the forms users bring back:

- a BOP results CSV: `scene_id,im_id,obj_id,score,R,t,time` (R: 9 numbers row-major, t: 3
  numbers in mm, space-separated; the header line optional);
- a JSON list of `{"image_id": int | "scene_id" + "im_id", "object": name or obj_id,
  "part_id": optional, "T_cam": 4x4 metres, "score": optional}`;
- a `datagen label-icp` output folder: its BOP scene's poses, matched to the ground
  truth's frames by (scene 0, im_id), or for a capture that was a YCB-Video video folder
  by that video's frame keys ("0048/000001");
- a folder of YCB-Video / DenseFusion results `.mat` files, one per frame: `poses` (N x 7:
  quaternion w x y z, then t in metres) with each row's class in `rois[:, 1]` (PoseCNN) or
  `cls_indexes`; a file is matched to a frame by its path (`NNNN/NNNNNN.mat`, also with a
  `-meta` or any suffix after the frame number) or, for toolbox-style `NNNNNN.mat` files,
  by its number as the index into the ground truth's frame list.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datagen.errors import InputError
from datagen.geometry.se3 import check_pose, length
from datagen.io.bop import load_scene_gt
from datagen.paths import decimal, read_json, read_text

#: a predicted pose farther than this from the camera is refused (metres)
MAX_DISTANCE_M = 100.0


@dataclass
class Prediction:
    T: np.ndarray  # T_cam_obj, or T_cam_part with part_id; metres
    obj: int | str  # obj_id / class index, or a name
    score: float = 1.0
    image_id: int | None = None  # a COCO image id of the ground truth
    scene_id: int | None = None
    im_id: int | None = None
    part_id: int | None = None
    frame_index: int | None = None  # the index into the ground truth's frames (toolbox .mat)
    frame_key: str | None = None  # a YCB-Video frame key, "0048/000001"


def _pose(T: object, where: str, path: Path) -> np.ndarray:
    try:
        M = np.asarray(T, float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: the pose is not a 4x4 of numbers", path) from None
    if M.shape != (4, 4):
        raise InputError(f"{where}: the pose must be 4x4, got shape {list(M.shape)}", path)
    bad = check_pose(M, tol=1e-3)
    if bad:
        raise InputError(f"{where}: {bad}", path)
    if length(M[:3, 3]) > MAX_DISTANCE_M:
        raise InputError(f"{where}: the pose is {length(M[:3, 3]):.3g} m from the "
                         f"camera (more than {MAX_DISTANCE_M:g} m: wrong units?)", path)
    return M


def read_predictions(path: Path) -> list[Prediction]:
    path = Path(path)
    if label_icp_manifest(path) is not None:
        return _read_label_icp(path)
    if path.is_dir():
        return _read_mats(path)
    if not path.is_file():
        raise InputError("predictions not found", path)
    if path.suffix.lower() == ".csv":
        return _read_csv(path)
    if path.suffix.lower() == ".json":
        return _read_json_list(path)
    raise InputError("predictions must be a BOP .csv, a .json list or a folder of .mat files",
                     path)


def _read_csv(path: Path) -> list[Prediction]:
    out = []
    rows = list(csv.reader(read_text(path, "BOP results").splitlines()))
    for k, row in enumerate(rows):
        if not row or (k == 0 and row[0].strip() == "scene_id"):
            continue
        where = f"line {k + 1}"
        if len(row) != 7:
            raise InputError(f"{where}: expected scene_id,im_id,obj_id,score,R,t,time; got "
                             f"{len(row)} fields", path)
        try:
            sid, iid, oid = int(row[0]), int(row[1]), int(row[2])
            score = float(row[3])
            R = np.array(row[4].split(), float).reshape(3, 3)
            t = np.array(row[5].split(), float).reshape(3) / 1000.0
        except ValueError:
            raise InputError(f"{where}: R must be 9 numbers and t 3 numbers (mm), "
                             "space-separated", path) from None
        if not np.isfinite(score):
            raise InputError(f"{where}: the score is not finite", path)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, t
        out.append(Prediction(_pose(T, where, path), oid, score, scene_id=sid, im_id=iid))
    return out


def _read_json_list(path: Path) -> list[Prediction]:
    data = read_json(path, "predictions")
    if not isinstance(data, list):
        raise InputError("expected a JSON list of predictions", path)
    out = []
    for k, p in enumerate(data):
        where = f"prediction {k}"
        if not isinstance(p, dict) or "T_cam" not in p or "object" not in p:
            raise InputError(f"{where}: needs 'object' and 'T_cam' (and 'image_id' or "
                             "'scene_id' + 'im_id')", path)
        obj = p["object"]
        if isinstance(obj, bool) or not isinstance(obj, (int, str)):
            raise InputError(f"{where}: 'object' must be a name or an obj_id", path)
        ints: dict[str, int | None] = {}
        for key in ("image_id", "scene_id", "im_id", "part_id"):
            v = p.get(key)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int)):
                raise InputError(f"{where}: {key!r} must be an integer", path)
            ints[key] = v
        if ints["image_id"] is None and (ints["scene_id"] is None or ints["im_id"] is None):
            raise InputError(f"{where}: needs 'image_id' or both 'scene_id' and 'im_id'", path)
        score = p.get("score", 1.0)
        if isinstance(score, bool) or not isinstance(score, (int, float)) or \
                not np.isfinite(score):
            raise InputError(f"{where}: 'score' must be a finite number", path)
        out.append(Prediction(_pose(p["T_cam"], where, path), obj, float(score),
                              image_id=ints["image_id"], scene_id=ints["scene_id"],
                              im_id=ints["im_id"], part_id=ints["part_id"]))
    return out


def label_icp_manifest(path: Path) -> dict | None:
    """The manifest of a `datagen label-icp` output folder, else None."""
    man_path = Path(path) / "dataset.json"
    if not man_path.is_file():
        return None
    man = read_json(man_path, "dataset.json")
    if isinstance(man, dict) and str(man.get("command", "")).startswith("datagen label-icp"):
        return man
    return None


def label_icp_video(path: Path) -> str | None:
    """For a label-icp output of a YCB-Video video folder, that video's name ("0048")."""
    man = label_icp_manifest(path)
    if man is None or (man.get("capture") or {}).get("layout") != "ycbv":
        return None
    return Path(str((man.get("config") or {}).get("capture", ""))).name


def _read_label_icp(root: Path) -> list[Prediction]:
    man = label_icp_manifest(root) or {}
    names = {int(o["obj_id"]): name for name, o in (man.get("objects") or {}).items()}
    video = label_icp_video(root)
    split = str((man.get("files") or {}).get("bop_split", "train"))
    gt_path = root / split / "000000" / "scene_gt.json"
    out = []
    for im, poses in load_scene_gt(gt_path).items():
        for k, g in enumerate(poses):
            out.append(Prediction(_pose(g.T_cam_obj, f"image {im}, entry {k}", gt_path),
                                  names.get(g.obj_id, g.obj_id), scene_id=0, im_id=im,
                                  frame_key=None if video is None else f"{video}/{im:06d}"))
    return out


def _read_mats(folder: Path) -> list[Prediction]:
    from scipy.spatial.transform import Rotation

    from datagen.io.values import numbers, read_mat

    files = sorted(folder.rglob("*.mat"))
    if not files:
        raise InputError("no .mat files in the predictions folder", folder)
    out = []
    for f in files:
        rel = f.relative_to(folder).as_posix()
        mat = read_mat(f)
        if "poses" not in mat:
            raise InputError("no 'poses' (N x 7: qw qx qy qz tx ty tz) in the results file", f)
        raw = np.atleast_2d(np.asarray(mat["poses"]))
        if raw.size == 0:
            continue
        poses = numbers(raw, raw.shape, "'poses'", f, finite=False)  # rows checked below
        if "rois" in mat:
            rois = np.atleast_2d(np.asarray(mat["rois"]))
            if rois.ndim != 2 or rois.shape[1] < 2:
                raise InputError(f"'rois' must be N x 6 (PoseCNN: batch, class, box, score), "
                                 f"got shape {list(rois.shape)}", f)
            cls = numbers(rois[:, 1], (len(rois),), "'rois' class column", f)
        elif "cls_indexes" in mat:
            raw_cls = np.asarray(mat["cls_indexes"]).ravel()
            cls = numbers(raw_cls, raw_cls.shape, "'cls_indexes'", f)
        else:
            raise InputError("no 'rois' or 'cls_indexes' to say each pose's class", f)
        if poses.ndim != 2 or poses.shape[1] != 7 or len(cls) != len(poses):
            raise InputError(f"'poses' must be N x 7 with one class per row (got "
                             f"{list(poses.shape)} poses, {len(cls)} classes)", f)
        m = re.fullmatch(r"(\d{4})/(\d{6})\D*\.mat", rel, re.ASCII)
        key = f"{m.group(1)}/{m.group(2)}" if m else None
        index = decimal(f.stem) if key is None else None
        if key is None and index is None:
            raise InputError("cannot tell the frame: name it NNNN/NNNNNN.mat (video/frame) or "
                             "NNNNNN.mat (index into the ground truth's frames)", f)
        for k, (q, c) in enumerate(zip(poses, cls, strict=True)):
            T = np.eye(4)
            w, x, y, z = q[:4]
            if not np.isfinite(q).all() or abs(np.linalg.norm(q[:4]) - 1) > 1e-3:
                raise InputError(f"row {k}: the pose must be finite with a unit quaternion "
                                 "(w x y z)", f)
            T[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
            T[:3, 3] = q[4:]
            if not float(c).is_integer():
                raise InputError(f"row {k}: the class {c!r} is not an integer", f)
            out.append(Prediction(_pose(T, f"row {k}", f), int(c), 1.0, frame_key=key,
                                  frame_index=index))
    return out
