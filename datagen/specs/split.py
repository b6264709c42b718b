"""Split an object's mesh into its parts by the spec's selectors, and the parts' centres of
mass (where the part frames sit)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from datagen.errors import InputError
from datagen.geometry.se3 import R_from_euler_deg
from datagen.o3d import load as load_open3d
from datagen.paths import meshes_dir
from datagen.specs.schema import ObjectSpec, Selector

if TYPE_CHECKING:
    import trimesh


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


def face_parts(spec: ObjectSpec, spec_path: Path, mesh: trimesh.Trimesh,
               load_mesh: Callable[[Path, float], trimesh.Trimesh]) -> np.ndarray:
    """(F,) part index per face; InputError on overlaps, empty parts or unassigned faces.
    `load_mesh(path, scale)` reads the meshes a `select: {mesh: ...}` part names."""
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
