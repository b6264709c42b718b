"""Files pybullet loads: part meshes (OBJ per part) and textured boxes, cached on disk."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from datagen.paths import cache_dir
from datagen.specs.load import ObjectModel

EXPORT_VERSION = "v3"  # part of the cache key: bump when the exported files change


def _closed(mesh) -> bool:  # noqa: ANN001 - a trimesh.Trimesh
    """Every edge shared by two faces (a closed surface has no visible back faces)."""
    import trimesh

    return bool(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).is_watertight)


def _two_sided(mesh):  # noqa: ANN001, ANN202 - trimesh.Trimesh in and out
    """The mesh with every face also wound the other way (pybullet culls back faces: an
    open scan, a part cut out of a mesh or a bowl's single sheet would be see-through),
    texture coordinates kept. The back faces get their own copy of the vertices: shared
    vertices would average each normal with its opposite to zero, and a zero normal is
    drawn black."""
    import trimesh

    v, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    n = len(v)
    visual = None
    uv = getattr(mesh.visual, "uv", None)
    if uv is not None:
        visual = trimesh.visual.TextureVisuals(uv=np.vstack([uv, uv]),
                                               material=mesh.visual.material)
    normals = np.asarray(mesh.vertex_normals)
    out = trimesh.Trimesh(np.vstack([v, v]), np.vstack([faces, faces[:, ::-1] + n]),
                          vertex_normals=np.vstack([normals, -normals]), process=False,
                          visual=visual)
    return out


def part_mesh_files(model: ObjectModel) -> list[Path]:
    """OBJ file per part (object frame, metres), exported once per model digest; open parts
    of an open mesh get their faces both ways round (parts of a closed mesh cover each other's
cuts).

    pybullet loads meshes from files reliably with both renderers (its in-memory vertex
    path is not drawn by the EGL plugin); textures travel as .mtl + image.
    """
    import shutil
    import tempfile

    import trimesh

    root = cache_dir() / "parts" / f"{model.name}-{model.digest}-{EXPORT_VERSION}"
    files = [root / f"part_{i:02d}" / "part.obj" for i in range(len(model.parts))]
    if all(f.exists() for f in files):
        return files
    cache_dir().mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=cache_dir()))
    two_sided = not _closed(model.mesh)
    for i, part in enumerate(model.parts):
        d = tmp / f"part_{i:02d}"
        d.mkdir()
        m = part.mesh
        has_tex = getattr(getattr(m.visual, "material", None), "image", None) is not None
        if not has_tex:
            m = trimesh.Trimesh(m.vertices, m.faces, process=False)
        if two_sided:
            m = _two_sided(m)
        m.export(str(d / "part.obj"), include_normals=True, mtl_name="part.mtl")
    try:
        root.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp, root)  # atomic: concurrent workers race harmlessly
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
    return files


def textured_box_file(half: np.ndarray, texture: Path, period: float) -> Path:
    """OBJ + MTL of a box with planar UVs per face (the texture repeats every `period` m),
    cached by size and texture."""
    import hashlib

    key = hashlib.sha256(f"{half.round(6).tolist()}|{texture.resolve()}|{period}".encode())
    root = cache_dir() / "boxes" / key.hexdigest()[:16]
    obj = root / "box.obj"
    if obj.exists():
        return obj
    root.mkdir(parents=True, exist_ok=True)
    hx, hy, hz = half
    lines, uvs, faces = [], [], []
    corners = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1)
                        for sz in (-1, 1)])
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in corners]
    # each face: 4 corner indices (counter-clockwise seen from outside) and its two UV axes
    quads = [((0, 2, 3, 1), (1, 2)), ((4, 5, 7, 6), (1, 2)),  # -x, +x
             ((0, 1, 5, 4), (0, 2)), ((2, 6, 7, 3), (0, 2)),  # -y, +y
             ((0, 4, 6, 2), (0, 1)), ((1, 3, 7, 5), (0, 1))]  # -z, +z
    for quad, (a, b) in quads:
        ids = []
        for c in quad:
            uvs.append(f"vt {corners[c][a] / period:.6f} {corners[c][b] / period:.6f}")
            ids.append((c + 1, len(uvs)))
        faces.append(ids)
    lines.append("mtllib box.mtl")
    lines.append("usemtl surface")
    lines += uvs
    for q in faces:
        lines.append("f " + " ".join(f"{v}/{t}" for v, t in q[:3]))
        lines.append("f " + " ".join(f"{v}/{t}" for v, t in (q[0], q[2], q[3])))
    import shutil

    shutil.copyfile(texture, root / "texture.png")
    (root / "box.mtl").write_text("newmtl surface\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\n"
                                  "map_Kd texture.png\n")
    tmp = root / "box.obj.tmp"
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, obj)
    return obj
