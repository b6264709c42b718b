"""Load a part spec: find its mesh, split it into parts, compute part frames T_obj_part."""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from datagen.errors import InputError
from datagen.geometry.se3 import R_from_euler_deg, make_T
from datagen.paths import (
    atomic_write_bytes,
    atomic_write_text,
    cache_dir,
    digest_by_stat,
    installed_version,
    meshes_dir,
    resolved,
)
from datagen.specs.schema import ObjectSpec, PartSpec, read_spec
from datagen.specs.split import face_parts, part_center_of_mass
from datagen.viz import color_for

if TYPE_CHECKING:
    import trimesh

log = logging.getLogger(__name__)

@dataclass
class Part:
    """One part of an object. `mesh` is in the object frame (metres)."""

    spec: PartSpec
    index: int  # position in the spec's part list (the pybullet link index)
    face_ids: np.ndarray  # (F_part,) indices into the object mesh's faces
    mesh: trimesh.Trimesh
    T_obj_part: np.ndarray  # (4, 4): origin at the centre of mass, axes per the spec
    com_method: str  # "volume", "volume-filled" or "surface"

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def id(self) -> int:
        return self.spec.id

    @property
    def affordance_id(self) -> int:
        return self.spec.affordance_id

    @property
    def color(self) -> np.ndarray:
        c = self.spec.color
        if c is not None:
            return np.array(c)
        return color_for(self.index) / 255.0


DEFAULT_MATERIAL_COLOR = (0.6, 0.6, 0.6)


@dataclass
class ObjectModel:
    """A loaded spec: the object mesh (metres, object frame) split into parts."""

    spec: ObjectSpec
    spec_path: Path
    mesh_path: Path
    mesh: trimesh.Trimesh
    parts: list[Part]
    digest: str  # sha256 of spec text + mesh bytes: identifies the exact part split
    face_part: np.ndarray = field(repr=False)  # (F,) part index of each face
    #: "image" (drawn with its texture), "missing" (its material names an image that is not
    #: there), "none" (no texture); None: not known (loaded without textures, for labels)
    texture: str | None = None

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def id(self) -> int:
        return self.spec.id

    @property
    def files(self) -> tuple[Path, Path]:
        """What the model is read from (a run never writes over them): spec and mesh."""
        return self.spec_path, self.mesh_path

    def part_material_color(self, index: int) -> np.ndarray:
        """Display RGB (0..1) part `index` is drawn in where the mesh has no texture: the
        part's own `color` (a real material of a procedural tool), else the object's
        `material.color`, else a neutral grey; never a label colour."""
        c = self.parts[index].spec.color
        if c is None:
            c = self.spec.material.color
        return np.array(c if c is not None else DEFAULT_MATERIAL_COLOR, float)


def find_specs(directory: Path) -> list[Path]:
    directory = Path(directory)
    if not directory.is_dir():
        raise InputError("spec directory not found", directory)
    return sorted(directory.glob("*.yaml")) + sorted(directory.glob("*.yml"))


def resolve_mesh_ref(spec: ObjectSpec, spec_path: Path, models_dirs: Sequence[Path] = ()
                     ) -> tuple[Path, np.ndarray | None]:
    """(path, T_obj_mesh or None) of the first existing candidate among spec.mesh, searched
    in: the spec's folder, meshes/, and each `models_dirs` entry (a dataset's models
    folder)."""
    roots = [spec_path.parent, meshes_dir(), *map(Path, models_dirs)]
    for cand in spec.mesh:
        for root in roots:
            p = resolved(root / cand.path)
            if p.is_file():
                T = None if cand.T_obj_mesh is None else \
                    np.asarray(cand.T_obj_mesh, float).reshape(4, 4)
                return p, T
    tried = ", ".join(c.path for c in spec.mesh)
    where = ", ".join(str(r) for r in roots)
    raise InputError(f"mesh not found: tried {tried} under {where}", spec_path)


def resolve_mesh(spec: ObjectSpec, spec_path: Path, models_dirs: Sequence[Path] = ()) -> Path:
    """The path of the first existing candidate mesh (see resolve_mesh_ref)."""
    return resolve_mesh_ref(spec, spec_path, models_dirs)[0]


def load_mesh(path: Path, scale: float, textures: bool = True) -> trimesh.Trimesh:
    """Load a mesh file as one Trimesh in metres, keeping face order (and UVs and texture
    images, if any, unless `textures` is False: a 4096x4096 YCB texture costs ~300 MB)."""
    import trimesh

    try:
        loaded = trimesh.load(str(path), force="mesh", process=False,
                              skip_materials=not textures)
    except Exception as e:  # trimesh raises many types for broken files
        raise InputError(f"cannot read mesh: {e}", path) from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError("mesh has no triangles", path)
    if scale != 1.0:
        loaded.apply_scale(scale)
    return loaded


def _digest(spec_path: Path, mesh_path: Path, scale: float,
            T_obj_mesh: np.ndarray | None = None) -> str:
    h = hashlib.sha256()
    h.update(spec_path.read_bytes())
    h.update(mesh_path.read_bytes())
    h.update(repr(float(scale)).encode())
    if T_obj_mesh is not None:
        h.update(np.asarray(T_obj_mesh, float).tobytes())
    return h.hexdigest()[:16]


def load_object(
    spec_path: Path,
    models_dirs: Sequence[Path] = (),
    mesh_override: Path | None = None,
    scale_override: float | None = None,
    textures: bool = True,
) -> ObjectModel:
    """Read a spec, load its mesh (or `mesh_override`, e.g. a BOP model in mm with
    `scale_override=0.001`), split it into parts and compute every T_obj_part. Labels alone
    need no `textures`."""
    spec_path = Path(spec_path)
    spec = read_spec(spec_path)
    T_obj_mesh = None
    if mesh_override:
        mesh_path = Path(mesh_override)
    else:
        mesh_path, T_obj_mesh = resolve_mesh_ref(spec, spec_path, models_dirs)
    scale = spec.scale if scale_override is None else scale_override
    key = None if textures else _cache_key(spec_path, mesh_path, scale, T_obj_mesh)
    if key is not None:
        cached = _cached(key)
        if cached is not None:  # the same spec and mesh bytes, split before
            cached.spec_path, cached.mesh_path = spec_path, mesh_path
            return cached
    import trimesh

    mesh = load_mesh(mesh_path, scale, textures)
    if T_obj_mesh is not None:  # e.g. a pybullet YCB mesh moved into the YCB-Video frame
        mesh.apply_transform(T_obj_mesh)
    face_part = face_parts(spec, spec_path, mesh, load_mesh)
    parts = []
    for i, ps in enumerate(spec.parts):
        face_ids = np.nonzero(face_part == i)[0]
        pm = mesh.submesh([face_ids], append=True)
        assert isinstance(pm, trimesh.Trimesh)
        com, method = part_center_of_mass(pm)
        R = R_from_euler_deg(ps.rotation_deg) if ps.rotation_deg is not None else np.eye(3)
        parts.append(Part(ps, i, face_ids, pm, make_T(R, com), method))
    # what trimesh cached while splitting (centroids, adjacency, hulls: ~5 MB a 16k-face
    # model) is dropped; it is recomputed where needed
    for m in (mesh, *(p.mesh for p in parts)):
        m._cache.clear()
    model = ObjectModel(spec, spec_path, mesh_path, mesh, parts,
                        _digest(spec_path, mesh_path, scale, T_obj_mesh), face_part,
                        texture_state(mesh_path, mesh) if textures else None)
    if key is not None:
        # the model as the cache gives it back, also on this first load: every run of the
        # same inputs then reads the same arrays
        model = replace(model, mesh=cast(Any, CachedMesh(model.mesh, arrays=True)),
                        parts=[replace(p, mesh=cast(Any, CachedMesh(p.mesh))) for p in parts])
        _store(key, model)
    return model


def texture_state(mesh_path: Path, mesh: trimesh.Trimesh) -> str:
    """"image", "missing" (an .mtl `map_Kd` names a file that is not there) or "none". An
    OBJ's texture is what its .mtl names (trimesh gives a mesh with UVs and no material a
    2 x 2 placeholder image)."""
    image = getattr(getattr(getattr(mesh, "visual", None), "material", None), "image", None)
    if mesh_path.suffix.lower() != ".obj":
        return "none" if image is None else "image"
    import re

    try:
        head = mesh_path.read_bytes()[:65536].decode("utf-8", "replace")
    except OSError:
        return "none"
    for lib in re.findall(r"^mtllib\s+(.+?)\s*$", head, re.M):
        mtl = mesh_path.parent / lib
        text = mtl.read_text("utf-8", "replace") if mtl.is_file() else ""
        for name in re.findall(r"^\s*map_Kd\s+(?:-\S+\s+\S+\s+)*(.+?)\s*$", text, re.M):
            return "image" if image is not None and (mtl.parent / name).is_file() \
                else "missing"
    return "none"


def warn_untextured(models: Sequence[ObjectModel]) -> None:
    """One line per model drawn in one flat colour for want of a texture: its texture image
    is missing, or it has none and its spec gives its parts no colours of their own."""
    for m in models:
        if m.texture == "missing":
            log.warning("%s: its texture image is missing; drawn in one flat colour (datagen "
                        "bake-textures makes one from posed real frames)", m.mesh_path)
        elif m.texture == "none" and all(p.spec.color is None for p in m.parts):
            log.warning("%s: no texture; drawn in one flat colour (datagen bake-textures "
                        "makes one from posed real frames)", m.mesh_path)


class CachedMesh:
    """A label-only mesh as the model cache holds it: what the ray-cast labeler reads
    (`vertices`, `faces`, `bounds`, `convex_hull.vertices`) as plain arrays, and the Trimesh
    itself pickled, rebuilt on first use of anything else. A labelling run reading models
    from the cache so never imports trimesh (~0.5 s of its start-up)."""

    def __init__(self, mesh: trimesh.Trimesh, arrays: bool = False) -> None:
        import pickle

        self._mesh: trimesh.Trimesh | None = None
        self._blob = pickle.dumps(mesh, protocol=pickle.HIGHEST_PROTOCOL)
        self._arrays: dict[str, np.ndarray] = {}
        self._hull: np.ndarray | None = None
        if arrays:  # (part meshes: not read by the labeler)
            self._arrays = {"vertices": np.array(mesh.vertices), "faces": np.array(mesh.faces),
                            "bounds": np.array(mesh.bounds)}
            try:
                self._hull = np.array(mesh.convex_hull.vertices)
            except Exception:  # degenerate (flat): convex_hull raises again where asked
                pass
            mesh._cache.clear()  # as load_object leaves it

    def trimesh(self) -> trimesh.Trimesh:
        if self._mesh is None:
            import pickle

            self._mesh = pickle.loads(self._blob)  # noqa: S301 - our own bytes
        return self._mesh

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name in ("_mesh", "_blob", "_arrays", "_hull"):
            raise AttributeError(name)  # (while unpickling)
        a = self._arrays.get(name)
        return a if a is not None else getattr(self.trimesh(), name)

    @property
    def convex_hull(self) -> Any:
        if self._hull is None:
            return self.trimesh().convex_hull
        return _Hull(self, self._hull)


class _Hull:
    """A CachedMesh's convex hull: its vertices stored, the rest from Trimesh's."""

    def __init__(self, owner: CachedMesh, vertices: np.ndarray) -> None:
        self._owner, self.vertices = owner, vertices

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name == "_owner":
            raise AttributeError(name)
        return getattr(self._owner.trimesh().convex_hull, name)


#: bump when what load_object computes changes: older cache files are then not read
MODEL_CACHE_VERSION = 2  # 2: meshes as CachedMesh


def _cache_key(spec_path: Path, mesh_path: Path, scale: float,
               T_obj_mesh: np.ndarray | None) -> str:
    """Of everything a label-only model is made from: the spec's and the mesh's bytes, the
    scale and placement, this loader's version and trimesh's."""
    def of_bytes() -> str:
        h = hashlib.sha256(f"{MODEL_CACHE_VERSION}:{installed_version('trimesh')}:".encode())
        h.update(_digest(spec_path, mesh_path, scale, T_obj_mesh).encode())
        h.update(hashlib.sha256(spec_path.read_bytes()).digest())
        h.update(hashlib.sha256(mesh_path.read_bytes()).digest())
        return h.hexdigest()

    placed = "" if T_obj_mesh is None else np.asarray(T_obj_mesh, float).tobytes().hex()
    return digest_by_stat("model", [spec_path, mesh_path],
                          f"{MODEL_CACHE_VERSION}:{installed_version('trimesh')}:"
                          f"{float(scale)!r}:{placed}", of_bytes)


def _cached(key: str) -> ObjectModel | None:
    """A label-only model loaded and split before (cache_dir()/models), or None. Loading
    and splitting a 16k-face mesh takes ~0.15 s; reading it back, a few ms."""
    import pickle

    path = cache_dir() / "models" / f"{key}.pkl"
    try:
        model = pickle.loads(path.read_bytes())  # noqa: S301 - our own cache files
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError,
            TypeError, ValueError):
        return None
    return model if isinstance(model, ObjectModel) else None


def _store(key: str, model: ObjectModel) -> None:
    import pickle

    try:
        atomic_write_bytes(cache_dir() / "models" / f"{key}.pkl",
                           pickle.dumps(model, protocol=pickle.HIGHEST_PROTOCOL))
    except OSError:  # a read-only cache is no reason to fail
        pass


def simple_model(name: str, obj_id: int, mesh: Path, affordance: str = "support",
                 scale: float = 1.0, parts: str | None = None) -> ObjectModel:
    """A model of a mesh that has no spec (distractors, occluders): one part, or the parts
    `parts` lists (the YAML lines of a spec's `parts:`); its spec is written once under the
    cache folder (DATAGEN_CACHE), so its digest is stable."""
    parts = parts or f"  - {{name: all, id: 1, affordance: {affordance}, select: rest}}\n"
    text = (f"name: {name}\nid: {obj_id}\nmesh: {Path(mesh).resolve()}\nscale: {scale}\n"
            f"parts:\n{parts}")
    path = cache_dir() / "specs" / f"{name}.yaml"
    if not path.exists() or path.read_text() != text:
        atomic_write_text(path, text)
    return load_object(path)


def load_named(folder: Path, names: Sequence[str],
               models_dirs: Sequence[Path] = ()) -> dict[str, ObjectModel]:
    """The specs `<folder>/<name>.yaml` for `names` (each loaded once), by name."""
    folder = Path(folder)
    twice = sorted({n for n in names if list(names).count(n) > 1})
    if twice:  # one model per name: a repeated name would be drawn twice, written once
        raise InputError(f"the objects name {twice[0]!r} twice: name each object once", folder)
    models = {}
    paths: dict[Path, str] = {}
    for name in names:
        path = spec_path_of(folder, name)
        if path in paths:
            raise InputError(f"objects {paths[path]!r} and {name!r} are the same spec "
                             f"({path.name}): name it once", folder)
        paths[path] = name
        models[name] = load_object(path, models_dirs)
    return models


def spec_path_of(folder: Path, name: str) -> Path:
    """`<folder>/<name>.yaml`, or else the one spec that lists `name` among its `names:`
    (or spoken name: "hammer" is the mallet, "power drill" 035_power_drill)."""
    if not name or "/" in name or "\\" in name or name.startswith("."):
        raise InputError(f"object name {name!r} is not a spec name", folder)
    path = folder / f"{name}.yaml"
    if path.exists():
        return path
    from datagen.specs.schema import read_spec

    def plain(n: str) -> str:
        return " ".join(n.lower().replace("_", " ").split())

    import difflib

    specs = find_specs(folder)
    spoken = {p: read_spec(p).spoken_names() for p in specs}
    named = [p for p in specs if plain(name) in map(plain, spoken[p])]
    if len(named) == 1:
        return named[0]
    if len(named) > 1:
        raise InputError(f"object {name!r} is a name of several specs ("
                         f"{', '.join(p.stem for p in named)}): use the spec name", folder)
    every = [p.stem for p in specs] + [n for p in specs for n in spoken[p]]
    close = difflib.get_close_matches(name, every, n=1, cutoff=0.6)
    hint = f"did you mean {close[0]!r}? " if close else ""
    raise InputError(f"unknown object {name!r}: no {name}.yaml, and no spec has it among its "
                     f"names ({hint}`datagen specs check` lists the {len(specs)} specs)",
                     folder)
