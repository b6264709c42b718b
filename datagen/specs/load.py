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
from datagen.o3d import load as load_open3d
from datagen.paths import (
    atomic_write_bytes,
    atomic_write_text,
    cache_dir,
    digest_by_stat,
    installed_version,
    meshes_dir,
)
from datagen.specs.schema import ObjectSpec, PartSpec, Selector, read_spec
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
            p = (root / cand.path).resolve()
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


def _region_mask(sel: Selector, pts: np.ndarray, bounds: np.ndarray,
                 normals: np.ndarray | None = None) -> np.ndarray:
    """Faces (by centroid `pts` and unit `normals`, object frame) inside every region the
    selector gives."""
    if sel.coords == "normalized":
        ext = np.where(bounds[1] - bounds[0] > 0, bounds[1] - bounds[0], 1.0)
        pts = (pts - bounds[0]) / ext
    elif sel.coords == "centered":
        pts = pts - bounds.mean(axis=0)
    mask = np.ones(len(pts), dtype=bool)
    if sel.box is not None:
        for ax in range(3):
            lo, hi = sel.box.min[ax], sel.box.max[ax]
            if lo is not None:
                mask &= pts[:, ax] >= lo
            if hi is not None:
                mask &= pts[:, ax] <= hi
    hs = sel.halfspace
    if hs is not None:
        if hs.axis is not None:
            s = pts[:, "xyz".index(hs.axis)]
        else:
            d = np.asarray(hs.direction, float)
            s = pts @ (d / np.linalg.norm(d))
        if hs.below is not None:
            mask &= s < hs.below
        if hs.above is not None:
            mask &= s >= hs.above
    if sel.obox is not None:
        R = R_from_euler_deg(sel.obox.rotation_deg)
        local = (pts - np.asarray(sel.obox.center)) @ R  # coordinates along the box axes
        mask &= (np.abs(local) <= np.asarray(sel.obox.half)).all(axis=1)
    cyl = sel.cylinder
    if cyl is not None:
        a = np.asarray(cyl.axis, float)
        a /= np.linalg.norm(a)
        rel = pts - np.asarray(cyl.point)
        h = rel @ a
        r = np.linalg.norm(rel - h[:, None] * a, axis=1)
        for v, (lo, hi) in ((r, cyl.radius), (h, cyl.height)):
            if lo is not None:
                mask &= v >= lo
            if hi is not None:
                mask &= v <= hi
    if sel.facing is not None:
        assert normals is not None
        mask &= ((np.asarray(sel.facing) - pts) * normals).sum(axis=1) > 0
    return mask


def _distance_to_surface(mesh: trimesh.Trimesh, pts: np.ndarray) -> np.ndarray:
    """Unsigned distance (metres) from points to a mesh surface (open3d raycasting scene)."""
    o3d = load_open3d()

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
        o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)),
    )
    return scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()


def _select(spec: ObjectSpec, spec_path: Path, mesh: trimesh.Trimesh) -> np.ndarray:
    """(F,) part index per face; InputError on overlaps, empty parts or unassigned faces."""
    import trimesh

    pts = mesh.triangles_center
    n_faces = len(pts)
    chosen = np.zeros((len(spec.parts), n_faces), dtype=bool)
    deferred = []
    for i, part in enumerate(spec.parts):
        sel = part.select
        if sel.rest:
            continue
        if sel.mesh is not None:
            part_path = (spec_path.parent / sel.mesh).resolve()
            if not part_path.is_file():
                part_path = meshes_dir() / sel.mesh
            pm = load_mesh(part_path, spec.scale)
            chosen[i] = _distance_to_surface(pm, pts) <= sel.mesh_tolerance
        elif sel.hull_depth is not None:
            deferred.append(i)
        else:
            chosen[i] = _region_mask(sel, pts, mesh.bounds, mesh.face_normals)
    if deferred:
        # Depth inside the convex hull of the faces no other explicit part took: a mug's
        # handle would otherwise pull the hull away from the body's outer wall.
        free = ~chosen.any(axis=0)
        base = mesh.submesh([np.nonzero(free)[0]], append=True) if free.any() else mesh
        assert isinstance(base, trimesh.Trimesh)
        hull_depth = _distance_to_surface(base.convex_hull, pts)
        for i in deferred:
            sel = spec.parts[i].select
            assert sel.hull_depth is not None
            m = _region_mask(sel, pts, mesh.bounds, mesh.face_normals) & \
                (hull_depth >= sel.hull_depth.min)
            if sel.hull_depth.max is not None:
                m &= hull_depth <= sel.hull_depth.max
            chosen[i] = m
    count = chosen.sum(axis=0)
    if (count > 1).any():
        i, j = np.nonzero(chosen[:, count > 1].any(axis=1))[0][:2]
        raise InputError(
            f"parts {spec.parts[i].name!r} and {spec.parts[j].name!r} both select "
            f"{int((chosen[i] & chosen[j]).sum())} faces (selectors must not overlap)",
            spec_path,
        )
    rest = [i for i, p in enumerate(spec.parts) if p.select.rest]
    unassigned = count == 0
    if rest:
        chosen[rest[0]] = unassigned
    elif unassigned.any():
        raise InputError(
            f"{int(unassigned.sum())} of {n_faces} faces are in no part "
            "(widen a selector or add a part with `select: rest`)",
            spec_path,
        )
    for i, part in enumerate(spec.parts):
        if not chosen[i].any():
            raise InputError(f"part {part.name!r} selects no faces", spec_path)
    return np.argmax(chosen, axis=0)


def cap_holes(mesh: trimesh.Trimesh) -> trimesh.Trimesh | None:
    """Close every boundary loop with a fan around its centroid (None if a boundary is not a
    set of simple loops). Planar cuts of closed meshes leave exactly such loops."""
    import trimesh

    m = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)  # merge duplicate vertices
    edges = m.edges  # directed, per face, in winding order
    sorted_e = np.sort(edges, axis=1)
    uniq, inverse, counts = np.unique(sorted_e, axis=0, return_inverse=True, return_counts=True)
    boundary = edges[counts[inverse.reshape(-1)] == 1]
    if len(boundary) == 0:
        return m
    nxt: dict[int, int] = {}
    for a, b in boundary:
        if a in nxt:
            return None  # a vertex with two outgoing boundary edges: not simple loops
        nxt[int(a)] = int(b)
    verts: list[np.ndarray] = [np.asarray(m.vertices)]
    faces: list[np.ndarray] = [np.asarray(m.faces)]
    n = len(m.vertices)
    seen: set[int] = set()
    for start in list(nxt):
        if start in seen:
            continue
        loop = [start]
        seen.add(start)
        while nxt.get(loop[-1], start) != start:
            v = nxt.get(loop[-1])
            if v is None or v in seen:
                return None
            loop.append(v)
            seen.add(v)
        centre = m.vertices[loop].mean(axis=0)
        verts.append(centre[None])
        # boundary edge a->b belongs to an existing face; the cap uses b->a to stay consistent
        faces.append(np.array([[loop[(k + 1) % len(loop)], loop[k], n]
                               for k in range(len(loop))]))
        n += 1
    return trimesh.Trimesh(np.vstack(verts), np.vstack(faces), process=False)


def part_center_of_mass(part_mesh: trimesh.Trimesh) -> tuple[np.ndarray, str]:
    """Centre of mass of a part (object frame) and the method used.

    1. "volume": the part is watertight with positive volume -> solid centre of mass.
    2. "volume-filled": its holes are simple boundary loops (as a planar cut leaves them);
       capped with fans around their centroids it is watertight -> solid centre of mass of
       the capped copy.
    3. "surface": otherwise (open scans) -> area-weighted centroid of its triangles, i.e. the
       centre of mass of a thin shell of uniform density.
    """
    if part_mesh.is_watertight and part_mesh.volume > 0:
        return np.asarray(part_mesh.center_mass, dtype=float), "volume"
    filled = cap_holes(part_mesh)
    if filled is not None and filled.is_watertight and filled.is_volume and filled.volume > 0:
        return np.asarray(filled.center_mass, dtype=float), "volume-filled"
    areas = part_mesh.area_faces
    return (part_mesh.triangles_center * areas[:, None]).sum(0) / areas.sum(), "surface"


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
    face_part = _select(spec, spec_path, mesh)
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
                 scale: float = 1.0) -> ObjectModel:
    """A one-part model of a mesh that has no spec (distractors, occluders): its spec is
    written once under the cache folder (DATAGEN_CACHE), so its digest is stable."""
    text = (f"name: {name}\nid: {obj_id}\nmesh: {Path(mesh).resolve()}\nscale: {scale}\n"
            f"parts:\n  - {{name: all, id: 1, affordance: {affordance}, select: rest}}\n")
    path = cache_dir() / "specs" / f"{name}.yaml"
    if not path.exists() or path.read_text() != text:
        atomic_write_text(path, text)
    return load_object(path)


def load_named(folder: Path, names: Sequence[str],
               models_dirs: Sequence[Path] = ()) -> dict[str, ObjectModel]:
    """The specs `<folder>/<name>.yaml` for `names` (each loaded once), by name."""
    folder = Path(folder)
    models = {}
    paths: dict[Path, str] = {}
    for name in dict.fromkeys(names):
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
