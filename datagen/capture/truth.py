"""A capture with its `truth.json` (what `datagen sample-dataset --layout capture` writes:
`{"objects": {name: T_world_obj 4x4}, "trajectory": [T_world_cam 4x4 per frame]}`, metres)
read as ground truth for `datagen eval poses`: frame i holds every object at
T_cam_obj = T_world_cam(i)^-1 T_world_obj. Frames are keyed by their file number, as
label-icp's BOP scene names them (im_id)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from datagen.capture.reader import Capture, read_capture
from datagen.errors import InputError
from datagen.geometry.se3 import check_pose, inv_T
from datagen.io.readers import FrameData, FrameRef, ModelRef
from datagen.paths import inside, read_json

MESH_EXT = (".obj", ".ply", ".stl", ".off", ".glb")


def is_capture_truth(root: Path) -> bool:
    return (Path(root) / "truth.json").is_file() and (Path(root) / "camera.json").is_file()


def _pose(value: object, what: str, path: Path) -> np.ndarray:
    try:
        T = np.asarray(value, float).reshape(4, 4)
    except (TypeError, ValueError):
        raise InputError(f"{what}: expected a 4x4 matrix", path) from None
    bad = check_pose(T, tol=1e-4) if np.all(np.isfinite(T)) else "not finite"
    if bad:
        raise InputError(f"{what}: {bad}", path)
    return T


@dataclass
class CaptureTruthReader:
    root: Path
    layout: str = "capture"
    split: str = ""
    cap: Capture = field(init=False)
    poses: dict[str, np.ndarray] = field(init=False)
    trajectory: list[np.ndarray] = field(init=False)

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        self.cap = read_capture(self.root)
        path = self.root / "truth.json"
        data = read_json(path, "truth.json")
        if not isinstance(data, dict) or not isinstance(data.get("objects"), dict) or \
                not isinstance(data.get("trajectory"), list):
            raise InputError('expected {"objects": {name: T_world_obj}, "trajectory": '
                             "[T_world_cam per frame]}", path)
        self.poses = {str(k): _pose(v, f"object {k!r}", path)
                      for k, v in data["objects"].items()}
        if len(data["trajectory"]) != len(self.cap):
            raise InputError(f"the trajectory has {len(data['trajectory'])} poses for "
                             f"{len(self.cap)} frames", path)
        self.trajectory = [_pose(v, f"trajectory pose {i}", path)
                           for i, v in enumerate(data["trajectory"])]

    def frames(self) -> list[FrameRef]:
        return [FrameRef(f"{self.cap.frame_id(i):06d}", 0, self.cap.frame_id(i))
                for i in range(len(self.cap))]

    def object_keys(self) -> list[str]:
        return list(self.poses)

    def model(self, key: str) -> ModelRef:
        d = inside(self.root / "models", key, "object name", self.root / "truth.json")
        meshes = sorted(p for p in d.glob("*") if p.suffix.lower() in MESH_EXT) \
            if d.is_dir() else []
        if meshes:
            return ModelRef(meshes[0], 1.0)
        # a shipped object: sample-dataset copies only the meshes from --models folders
        from datagen.paths import specs_dir
        from datagen.specs.load import find_specs, resolve_mesh
        from datagen.specs.schema import read_spec

        for p in find_specs(specs_dir()):
            spec = read_spec(p)
            if spec.name == key:
                return ModelRef(resolve_mesh(spec, p), spec.scale)
        raise InputError(f"no mesh for object {key!r} (expected a mesh file in "
                         f"models/{key}/, or a shipped part spec of that name)", self.root)

    def read(self, ref: FrameRef) -> FrameData:
        i = [self.cap.frame_id(k) for k in range(len(self.cap))].index(ref.im_id)
        T_cw = inv_T(self.trajectory[i])
        names = list(self.poses)
        return FrameData(ref, self.cap.K, self.cap.width, self.cap.height,
                         str(self.cap.rgb[i].relative_to(self.root)), None, names,
                         [T_cw @ self.poses[n] for n in names], [])
