"""BOP writer (bop19 layout) with the datagen part extension.

Per scene `<root>/<split>/<scene:06d>/`: rgb/, depth/ (uint16, mm = value x depth_scale),
mask/ (amodal, object rendered alone), mask_visib/, scene_camera.json, scene_gt.json,
scene_gt_info.json; extension: scene_gt_parts.json (part poses). See docs/formats.md.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from datagen.io.images import write_png
from datagen.labels.instances import InstanceLabel
from datagen.labels.records import FrameRecord
from datagen.masks import CropMask
from datagen.paths import atomic_write_text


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
                labels: Sequence[InstanceLabel], png: Callable = write_png) -> None:
    """mask/ (amodal; the visible mask when the amodal extent is unknown) and mask_visib/
    of one frame. `png` writes one image (e.g. `BackgroundWriter.png`)."""
    sd = scene_dir(root, split, scene_id)
    for gt, lab in enumerate(labels):
        visib = _mask255(lab.mask)
        amodal = _mask255(lab.amodal.mask) if lab.amodal is not None else visib
        png(sd / "mask" / f"{im_id:06d}_{gt:06d}.png", amodal)
        png(sd / "mask_visib" / f"{im_id:06d}_{gt:06d}.png", visib)


def _R_t_mm(T: list[list[float]]) -> tuple[list[float], list[float]]:
    A = np.asarray(T)
    return [float(x) for x in A[:3, :3].reshape(9)], [float(x) * 1000.0 for x in A[:3, 3]]


SCENE_FILES = ("scene_camera", "scene_gt", "scene_gt_info", "scene_gt_parts")


class SceneFilesWriter:
    """The scene files `names` for records that arrive grouped by scene (item order): each
    scene is written when the next one starts, so memory holds one scene at a time."""

    def __init__(self, root: Path, split: str, names: Sequence[str] = SCENE_FILES) -> None:
        self.root, self.split, self.names = Path(root), split, tuple(names)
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
        k = str(r["im_id"])
        cam = {"cam_K": r["cam_K"], "depth_scale": r["depth_scale"]}
        if "T_cam_world" in r:
            R, t = _R_t_mm(r["T_cam_world"])
            cam.update(cam_R_w2c=R, cam_t_w2c=t)
        gt, info, parts = [], [], []
        for inst in r["instances"]:
            R, t = _R_t_mm(inst["T_cam_obj"])
            gt.append({"cam_R_m2c": R, "cam_t_m2c": t, "obj_id": inst["obj_id"]})
            info.append({"bbox_obj": inst["bbox_obj"], "bbox_visib": inst["bbox_visib"],
                         "px_count_all": inst["px_count_all"],
                         "px_count_valid": inst["px_count_all"],
                         "px_count_visib": inst["px_count_visib"],
                         "visib_fract": inst["visib_fract"] or 0.0})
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
            data = dict(sorted(self.data[name].items(), key=lambda kv: int(kv[0])))
            p = sd / f"{name}.json"
            atomic_write_text(p, json.dumps(data, indent=1, sort_keys=True))
            self.written.append(p)
        self.done.add(self.scene)
        self.scene = None

    def close(self) -> list[Path]:
        self._flush()
        return self.written
