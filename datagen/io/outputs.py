"""A datagen output read back, checked once for every command that reads one (show, report,
refer): its COCO views field by field as docs/formats.md has them, its images at the size
the COCO file records, and the parts of its dataset.json that are drawn or used. A tampered
or broken output is refused in one line naming the file, the entry and the field, before
any of them indexes a field or does arithmetic on it."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TypeGuard

import numpy as np

from datagen.errors import InputError
from datagen.io.coco import finite_box, read_coco
from datagen.io.values import MAX_DISTANCE_M, checked_K
from datagen.paths import read_json, relative_path

VIEWS = ("objects", "parts", "affordances")
#: the pose each view's annotations carry (4x4, metres)
POSE_KEY = {"objects": "T_cam_obj", "parts": "T_cam_part"}
#: integer fields: of every image where present; of the annotations of each view where
#: present, and the ones each view's annotations must have
IMAGE_INTS = ("scene_id", "im_id", "pair_im_id", "base_image_id", "license")
ANN_INTS = ("gt_index", "part_id", "affordance_id", "object_ann_id", "source_image_id",
            "source_ann_id", "depth_order")
NEEDED_INTS = {"parts": ("object_ann_id",), "affordances": ("object_ann_id",)}


def _is_int(v: object) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _is_number(v: object) -> TypeGuard[float]:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def view_path(root: Path, view: str) -> Path:
    path = Path(root) / "coco" / f"{view}.json"
    if not path.is_file():
        have = sorted(p.stem for p in (Path(root) / "coco").glob("*.json"))
        raise InputError(f"no coco/{view}.json (this output has: {', '.join(have) or 'none'})",
                         root)
    return path


def read_view(root: Path, view: str) -> dict:
    """coco/<view>.json of the output `root`, every field a reader uses checked: read_coco's
    checks (ids, sizes, references, boxes), and per image a file_name inside the output,
    integer ids, a pinhole cam_K; per annotation a bbox inside its image, an area, finite
    rigid poses near the camera, visibilities in [0, 1], integer ids (object_ann_id where
    the view needs one)."""
    if view not in VIEWS:
        raise InputError(f"unknown view {view!r} (objects, parts or affordances)")
    path = view_path(root, view)
    data = read_coco(path)
    sizes = {}
    for im in data["images"]:
        where = f"{path}: image {im['id']}"
        check_image_entry(im, where)
        sizes[im["id"]] = (im["width"], im["height"])
    for a in data["annotations"]:
        check_annotation(a, view, sizes[a["image_id"]], f"{path}: annotation {a['id']}")
    return data


def check_image_entry(im: dict, where: str) -> None:
    relative_path(im.get("file_name"), "file_name", where)
    for key in IMAGE_INTS:
        if key in im and not _is_int(im[key]):
            raise InputError(f"{key} must be an integer, got {im[key]!r}", where)
    for key in ("part_label_file", "affordance_label_file"):
        if key in im:
            relative_path(im[key], key, where)
    if "cam_K" in im:
        checked_K(im["cam_K"], im["width"], im["height"], f"{where}: cam_K")


def check_annotation(a: dict, view: str, size: tuple[int, int], where: str) -> None:
    w, h = size
    for key in ANN_INTS:
        if key in a and not _is_int(a[key]):
            raise InputError(f"{key} must be an integer, got {a[key]!r}", where)
    for key in NEEDED_INTS.get(view, ()):
        if key not in a:
            raise InputError(f"{key} is missing (every {view} annotation names its object)",
                             where)
    if "segmentation" not in a:
        raise InputError("segmentation is missing", where)
    box = a.get("bbox")
    if not finite_box(box):
        raise InputError("bbox must be 4 finite numbers [x, y, w, h] with w, h >= 0", where)
    assert isinstance(box, list)
    x, y, bw, bh = box
    if x < -0.5 or y < -0.5 or x + bw > w + 0.5 or y + bh > h + 0.5:
        raise InputError(f"bbox {box} lies outside the {w}x{h} image", where)
    area = a.get("area")
    if not _is_number(area) or not 0 <= area <= w * h:
        raise InputError(f"area must be a pixel count from 0 to {w * h}, got {area!r}", where)
    v = a.get("visib_fract", 0.0)
    if not _is_number(v) or not 0 <= v <= 1 + 1e-6:
        raise InputError(f"visib_fract must be a number in [0, 1], got {v!r}", where)
    pose = POSE_KEY.get(view)
    if pose is not None and a.get(pose) is not None:
        checked_transform(a[pose], pose, where)


def checked_transform(value: object, what: str, where: str | Path,
                      max_m: float = MAX_DISTANCE_M) -> np.ndarray:
    """A 4x4 rigid transform (metres): finite numbers, orthonormal rotation, last row
    [0, 0, 0, 1], its translation within `max_m` of the origin."""
    from datagen.geometry.se3 import check_pose, length

    try:
        T = np.asarray(value, float)
    except (TypeError, ValueError):
        T = np.zeros(0)
    if T.shape != (4, 4):
        raise InputError(f"{what} must be a 4x4 of numbers", where)
    bad = check_pose(T, tol=1e-3)
    if bad:
        raise InputError(f"{what}: {bad.replace('NaN or inf', 'NaN or infinity')}", where)
    d = length(T[:3, 3])
    if d > max_m:
        raise InputError(f"{what}: {d:.3g} m from the camera (more than {max_m:g} m)", where)
    return T


def read_view_image(root: Path, im: dict, where: str | Path) -> np.ndarray:
    """The colour image of COCO image entry `im` (checked by read_view), RGB uint8, of the
    size the entry records (a mask of the COCO file is decoded at that size)."""
    import cv2

    rel = relative_path(im.get("file_name"), f"image {im['id']}: file_name", where)
    path = Path(root) / rel  # parts-from-poses links its images here: the link is followed
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR) if path.is_file() else None
    if bgr is None:
        raise InputError(f"image {im['id']}: cannot read {im.get('file_name')}", where)
    h, w = bgr.shape[:2]
    if (w, h) != (im["width"], im["height"]):
        raise InputError(f"image {im['id']}: {im['file_name']} is {w}x{h}, the COCO file "
                         f"says {im['width']}x{im['height']}", where)
    return np.ascontiguousarray(bgr[..., ::-1])


def read_manifest(root: Path) -> dict | None:
    """dataset.json of the output (None where there is none), an object whose `scenes`
    histograms (render's camera coverage and scene content) are well-formed where present."""
    path = Path(root) / "dataset.json"
    if not path.is_file():
        return None
    man = read_json(path, "dataset.json")
    if not isinstance(man, dict):
        raise InputError("expected a JSON object", path)
    scenes = man.get("scenes")
    if scenes is None:
        return man
    if not isinstance(scenes, dict):
        raise InputError("scenes must be an object", path)
    cam = scenes.get("camera")
    if cam is not None:
        if not isinstance(cam, dict):
            raise InputError("scenes.camera must be an object", path)
        for key in ("yaw_deg", "pitch_deg", "distance_m"):
            if key in cam:
                histogram(cam[key], f"scenes.camera.{key}", path)
    for key in ("object_share", "clutter_per_scene", "visib_fract"):
        if isinstance(scenes.get(key), dict) and scenes[key].get("n"):
            histogram(scenes[key], f"scenes.{key}", path)
    return man


def histogram(value: object, what: str, where: Path) -> None:
    """{bins: k + 1 increasing finite edges, counts: k non-negative integers}."""
    ok = isinstance(value, dict) and isinstance(value.get("bins"), list) and \
        isinstance(value.get("counts"), list)
    if ok:
        assert isinstance(value, dict)
        bins, counts = value["bins"], value["counts"]
        ok = len(bins) >= 2 and len(counts) == len(bins) - 1 and \
            all(_is_number(b) for b in bins) and all(_is_int(c) and c >= 0 for c in counts) \
            and bool(np.all(np.diff(np.asarray(bins, float)) > 0))
    if not ok:
        raise InputError(f"{what} must be a histogram {{bins: increasing edges, counts: one "
                         "count per bin}", where)


def read_roots(root: Path, manifest: dict | None) -> tuple[Path, ...]:
    """The folders an output's readers read from: the output, and for parts-from-poses the
    source dataset its images link to (dataset.json's source_dataset_abs); nothing written
    may land in either."""
    src = manifest.get("source_dataset_abs") if manifest else None
    extra = (Path(src),) if isinstance(src, str) and src and Path(src).is_dir() else ()
    return (Path(root), *extra)
