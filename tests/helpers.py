"""Helpers shared by the end-to-end tests."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
from pathlib import Path

import cv2
import numpy as np
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from datagen.masks import encode_rle, mask_to_polygons


def tree_digest(root: Path) -> dict[str, str]:
    """sha256 of every dataset file (the done records excluded)."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_file() and not rel.startswith(".done"):
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def gt_as_detections_ap(coco_json: Path) -> float:
    """COCOeval segm AP with the ground truth scored as detections (1.0 when consistent)."""
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO(str(coco_json))
        dets = [{"image_id": a["image_id"], "category_id": a["category_id"],
                 "segmentation": a["segmentation"], "score": 1.0, "bbox": a["bbox"]}
                for a in gt.dataset["annotations"]]
        ev = COCOeval(gt, gt.loadRes(dets), "segm")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return float(ev.stats[0])


def kill_and_resume(args: list[str], out: Path, after: int) -> None:
    """Run `datagen <args>` (writing to `out`) as a process, SIGKILL it once `after` items
    are done, then finish the run with --resume. The killed run must not have merged."""
    import os
    import signal
    import subprocess
    import sys
    import time

    cmd = [sys.executable, "-m", "datagen", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list((out / ".done").glob("0*.json"))) < after:
        if proc.poll() is not None:
            raise AssertionError(f"the run ended before {after} items were done: {cmd}")
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "dataset.json").exists()  # killed before the merge
    subprocess.run([*cmd, "--resume"], check=True, capture_output=True)


def make_set(root: Path, n_images: int = 3, w: int = 160, h: int = 120, seed: int = 0,
             polygons: bool = False, cat_ids: tuple[int, ...] = (1, 2)) -> Path:
    """Images with a textured background and 3 ellipses each."""
    rng = np.random.default_rng(seed)
    (root / "images").mkdir(parents=True)
    images, anns = [], []
    for i in range(n_images):
        img = (rng.random((h, w, 3)) * 60 + 80).astype(np.uint8)
        masks = []
        for cx, cy in [(35, 35), (115, 40), (80, 90)]:
            m = np.zeros((h, w), np.uint8)
            cv2.ellipse(m, (cx + int(rng.integers(-4, 5)), cy), (18, 11),
                        float(rng.uniform(0, 180)), 0, 360, 1, -1)
            img[m > 0] = rng.integers(0, 255, 3)
            masks.append(m > 0)
        images.append({"id": i + 10, "file_name": f"images/{i}.png", "width": w, "height": h})
        cv2.imwrite(str(root / f"images/{i}.png"), img)
        for k, m in enumerate(masks):
            seg = mask_to_polygons(m) if polygons else encode_rle(m)
            anns.append({"id": len(anns) + 100, "image_id": i + 10,
                         "category_id": cat_ids[k % len(cat_ids)], "segmentation": seg,
                         "area": int(m.sum()), "bbox": [0, 0, 1, 1], "iscrowd": 0})
    cats = [{"id": c, "name": f"thing{c}", "supercategory": "x"} for c in sorted(set(cat_ids))]
    path = root / "annotations.json"
    path.write_text(json.dumps({"images": images, "annotations": anns, "categories": cats}))
    return path




#: the public attribute names of FiftyOne's `Detection` (fiftyone 1.22.1, `dir(Detection)`):
#: FiftyOne's COCO parser refuses an annotation key with any of these names, or one that
#: starts with "_" (its `DynamicEmbeddedDocumentException: ... reserved keyword`)
FIFTYONE_DETECTION_RESERVED = frozenset(
    "STRICT attributes bounding_box clean clear_field confidence copy delete_attribute "
    "export_mask fancy_repr field_names field_to_mongo field_to_python from_dict from_json "
    "from_mask get_attribute_value get_field get_mask get_text_score has_attribute has_field "
    "has_mask id import_mask index instance_id iter_attributes iter_fields label mask "
    "mask_path merge my_metaclass set_attribute_value set_field tags to_dict to_json "
    "to_mongo to_polyline to_segmentation to_shapely validate".split())
#: the keys FiftyOne's parser reads itself rather than as attributes
FIFTYONE_COCO_KEYS = frozenset({"id", "image_id", "category_id", "bbox", "segmentation",
                                "area", "iscrowd", "score", "keypoints", "num_keypoints"})


def fiftyone_detections(coco_json: Path) -> int:
    """Parse every annotation of a COCO file as FiftyOne's COCO importer does
    (`fiftyone.utils.coco.load_coco_detection_annotations(extra_attrs=True)`, then
    `to_detection(load_segmentation=True)`), where fiftyone is installed; otherwise check the
    annotation keys against its reserved names. Returns the number of detections."""
    data = json.loads(coco_json.read_text())
    try:
        from fiftyone_check import count_detections
    except ImportError:
        for a in data["annotations"]:
            extras = set(a) - FIFTYONE_COCO_KEYS
            bad = sorted(k for k in extras
                         if k in FIFTYONE_DETECTION_RESERVED or k.startswith("_"))
            assert not bad, f"{coco_json.name}: FiftyOne reserves {bad}"
        return len(data["annotations"])
    return count_detections(coco_json)


def consumer_python(env_var: str, module: str) -> str | None:
    """A Python that imports `module`: the one named by the environment variable `env_var`,
    else this one; None when neither does (the consumer is not installed here)."""
    import os
    import subprocess
    import sys

    py = os.environ.get(env_var) or sys.executable
    ok = subprocess.run([py, "-c", f"import {module}"], capture_output=True,
                        env={**os.environ, "EGL_PLATFORM": "surfaceless"})
    return py if ok.returncode == 0 else None


def renderer_or_skip(backend: str, **kw: object):  # noqa: ANN201 - a pybullet Renderer
    """A Renderer of `backend`; the test is skipped only when that backend is "egl" and no
    EGL context can be made here (a failure of "tiny" is a failure)."""
    import pytest

    from datagen.render.pybullet_backend import Renderer

    try:
        return Renderer(backend=backend, **kw)  # type: ignore[arg-type]
    except RuntimeError as e:
        if backend != "egl":
            raise
        pytest.skip(f"EGL not available: {e}")


def egl_available() -> bool:
    from datagen.render.pybullet_backend import Renderer

    try:
        r = Renderer(backend="egl")
    except RuntimeError:
        return False
    if hasattr(r, "close"):
        r.close()
    return True


def two_part_spec(tmp_path: Path, material: str = "material: {color: [0.2, 0.5, 0.8]}\n",
                  open_top: bool = False) -> Path:
    """A spec (returned: its YAML) of a 10 x 6 x 4 cm box, or with `open_top` the lower half
    of a sphere (a bowl-like open sheet), in two parts (left: grasp, right: cut), with the
    YAML `material` line."""
    import trimesh

    mesh = trimesh.creation.box(extents=(0.1, 0.06, 0.04))
    if open_top:
        s = trimesh.creation.icosphere(subdivisions=3, radius=0.06)
        mesh = s.submesh([np.flatnonzero(s.triangles_center[:, 2] < 0)], append=True)
    mesh.export(tmp_path / "obj.obj")
    (tmp_path / "thing.yaml").write_text(
        "name: thing\nid: 7\nmesh: obj.obj\n" + material +
        "parts:\n  - {name: left, id: 1, affordance: grasp, select: {halfspace: "
        "{axis: x, below: 0.5}}}\n  - {name: right, id: 2, affordance: cut, select: rest}\n")
    return tmp_path / "thing.yaml"


def assert_same_labels(raycast: Path, other: Path) -> None:
    """Two render outputs of the same seed (2 colour images, COCO, masks, depth): every
    label file the same bytes, every colour image different (another drawer's)."""
    a, b = tree_digest(raycast), tree_digest(other)
    assert a.keys() == b.keys()
    rgb = [k for k in a if "/rgb/" in k]
    labels = [k for k in a if k not in rgb and k != "dataset.json"]
    assert len(rgb) == 2 and any(k.startswith("coco/") for k in labels)
    assert any("/mask_visib/" in k for k in labels) and any("/depth/" in k for k in labels)
    assert [k for k in labels if a[k] != b[k]] == []
    assert all(a[k] != b[k] for k in rgb)
