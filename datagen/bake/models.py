"""The meshes of --models, found by the source's object names and placed in the frame of the
source's poses.

A models folder is laid out as YCB-Video's (`<name>/textured_simple.obj`, `textured.obj`, or
the one mesh in `<name>/`), flat (`<name>.obj|.ply`) or as BOP's (`obj_NNNNNN.ply`). Where the
source has its own models (YCB-Video's `models/`, a BOP `models/` in mm), a --models mesh in
another file is checked to be the same object and placed onto it: its units from the bounding
boxes (metres, mm or cm), its offset from their centres (BOP's ycbv models are YCB-Video's,
centred), and refused unless its surface then lies on the source model's (median distance
under 1.5 mm); a rotated frame is refused, not guessed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datagen.errors import InputError
from datagen.io.readers import YCBV_MODEL_FILES

MESH_EXT = (".obj", ".ply")
#: metres per unit a mesh may be in
UNITS = (1.0, 0.01, 0.001)
MAX_PLACEMENT_MM = 1.5


@dataclass
class Model:
    name: str
    path: Path  # the mesh file in --models
    rel: Path  # its path inside --models (the baked model goes to the same place in --out)
    vertices: np.ndarray  # (V, 3), the file's units and frame
    faces: np.ndarray  # (F, 3)
    uv: np.ndarray | None  # (V, 2) texture coordinates of the file, if any
    scale: float  # metres per unit
    offset: np.ndarray  # (3,) metres: p_source = scale · p + offset

    def placed(self) -> np.ndarray:
        """The vertices in metres, in the frame of the source's poses."""
        return self.vertices * self.scale + self.offset


def find_mesh(models_dir: Path, name: str) -> Path | None:
    d = Path(models_dir) / name
    if d.is_dir():
        for f in YCBV_MODEL_FILES:
            if (d / f).is_file():
                return d / f
        found = sorted(p for p in d.iterdir() if p.suffix.lower() in MESH_EXT and p.is_file())
        if len(found) == 1:
            return found[0]
        if found:
            raise InputError(f"several meshes for {name!r} ({', '.join(p.name for p in found)})"
                             f": keep one, or name it textured_simple.obj", d)
    for ext in MESH_EXT:
        if (Path(models_dir) / f"{name}{ext}").is_file():
            return Path(models_dir) / f"{name}{ext}"
    return None


def load_model(models_dir: Path, name: str, own: tuple[Path, float] | None) -> Model | None:
    """The model `name` of --models placed onto the source's own model `own` (mesh, metres
    per unit) where there is one; None when --models has no mesh of that name."""
    path = find_mesh(models_dir, name)
    if path is None:
        return None
    V, F, uv = _read(path)
    if own is not None and own[0].resolve() == path.resolve():
        return Model(name, path, path.relative_to(models_dir), V, F, uv, own[1], np.zeros(3))
    if own is not None and own[0].is_file():
        oV, oF, _ = _read(own[0])
        scale, offset = _place(V, oV * own[1], oF, path, own[0])
    else:  # no model of the source's: the poses are taken to be in this mesh's frame
        ext = float(np.max(np.ptp(V, axis=0)))
        scale, offset = (0.001 if ext > 5.0 else 1.0), np.zeros(3)
    return Model(name, path, path.relative_to(models_dir), V, F, uv, scale, offset)


def _read(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    from datagen.specs.load import load_mesh

    m = load_mesh(path, 1.0, textures=False)
    uv = getattr(m.visual, "uv", None)
    V = np.asarray(m.vertices, np.float64)
    if not np.isfinite(V).all():
        raise InputError("mesh has vertices that are not finite numbers", path)
    return V, np.asarray(m.faces, np.int64), None if uv is None else np.asarray(uv, np.float64)


def _place(V: np.ndarray, oV_m: np.ndarray, oF: np.ndarray, path: Path, own: Path
           ) -> tuple[float, np.ndarray]:
    from datagen.o3d import load as load_open3d

    ext, oext = np.ptp(V, axis=0), np.ptp(oV_m, axis=0)
    ratio = oext / np.maximum(ext, 1e-12)
    scale = next((u for u in UNITS if np.all(np.abs(ratio / u - 1) < 0.03)), None)
    if scale is None:
        raise InputError(f"not the shape of the source's model {own} (bounding box "
                         f"{_mm(ext)} in its units vs {_mm(oext * 1000)} mm)", path)
    centre = (V.min(0) + V.max(0)) / 2 * scale
    offset = (oV_m.min(0) + oV_m.max(0)) / 2 - centre
    o3d = load_open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(oV_m.astype(np.float32)),
                        o3d.core.Tensor(oF.astype(np.uint32)))
    pts = V[:: max(1, len(V) // 2000)] * scale + offset
    d = scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()
    med = float(np.median(d)) * 1000
    if med > MAX_PLACEMENT_MM:
        raise InputError(f"does not lie on the source's model {own} (median distance "
                         f"{med:.1f} mm after matching units and centres): its frame differs "
                         "by more than a shift; give the models the poses refer to", path)
    return scale, offset


def _mm(v: np.ndarray) -> str:
    return " x ".join(f"{x:.3g}" for x in v)
