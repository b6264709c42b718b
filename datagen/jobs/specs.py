"""`datagen specs check` (validate every spec; split the meshes that can be found) and
`datagen specs preview` (the object from 4 views, coloured by part, part frames drawn)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from rich.console import Console
from rich.table import Table

from datagen.errors import InputError
from datagen.geometry.camera import Camera, project
from datagen.geometry.se3 import inv_T, look_at, transform_points
from datagen.io.images import write_png
from datagen.paths import specs_dir
from datagen.render.lighting import Light
from datagen.render.pybullet_backend import Renderer
from datagen.specs.load import ObjectModel, find_specs, load_object, resolve_mesh
from datagen.specs.schema import read_spec
from datagen.viz import color_for, grid


def check_specs(directory: Path | None, models: Sequence[Path], console: Console) -> None:
    """Print the table of every spec (valid, and its mesh found and split cleanly, or what
    is wrong) on `console`, then raise InputError naming the specs that failed, if any.

    A spec whose mesh is not present (YCB-Video models are not shipped) is checked for its
    schema only and reported as such; pass `--models` to check the split too.
    """
    directory = Path(directory) if directory else specs_dir()
    paths = find_specs(directory)
    if not paths:
        raise InputError("no *.yaml specs found", directory)
    table = Table(title=f"part specs in {directory}")
    for col in ("spec", "object (id)", "mesh", "parts", "status"):
        table.add_column(col)
    failed: list[str] = []
    seen_keys: dict[tuple[str, object], str] = {}
    for p in paths:
        try:
            spec = read_spec(p)
            for key, val in (("id", spec.id), ("name", spec.name)):
                if (key, val) in seen_keys:
                    raise InputError(f"object {key} {val!r} also used by "
                                     f"{seen_keys[(key, val)]}", p)
                seen_keys[(key, val)] = p.name
            try:
                resolve_mesh(spec, p, models)
            except InputError:
                table.add_row(p.name, f"{spec.name} ({spec.id})", "not found",
                              str(len(spec.parts)), "schema ok (mesh not present)")
                continue
            m = load_object(p, models)
            desc = ", ".join(f"{q.name}:{q.spec.affordance}[{len(q.face_ids)}]" for q in m.parts)
            table.add_row(p.name, f"{spec.name} ({spec.id})", m.mesh_path.name, desc,
                          "[green]ok[/green]")
        except InputError as e:
            failed.append(p.name)
            table.add_row(p.name, "", "", "", f"[red]{e.problem}[/red]")
    console.print(table)
    if failed:
        raise InputError(f"{len(failed)} of {len(paths)} specs failed ({', '.join(failed[:5])}"
                         f"{', ...' if len(failed) > 5 else ''}): see the table above",
                         directory)


VIEW_DIRS = [(1.0, -1.0, 0.7), (-1.0, 1.0, 0.7), (0.0, -0.02, 1.0), (0.0, -1.0, 0.0)]
VIEW_NAMES = ["iso +x-y", "iso -x+y", "top (-z)", "front (+y)"]


def _draw_frame(img: np.ndarray, T_cam_part: np.ndarray, K: np.ndarray, length: float) -> None:
    pts = np.array([[0, 0, 0], [length, 0, 0], [0, length, 0], [0, 0, length]], float)
    cam_pts = transform_points(T_cam_part, pts)
    if (cam_pts[:, 2] <= 0).any():
        return
    uv = np.round(project(cam_pts, K)).astype(int)
    o = tuple(int(v) for v in uv[0])
    for k, col in enumerate([(255, 40, 40), (40, 200, 40), (60, 90, 255)]):
        cv2.line(img, o, tuple(int(v) for v in uv[k + 1]), col, 2, cv2.LINE_AA)
    cv2.circle(img, o, 3, (0, 0, 0), -1)


def render_preview(model: ObjectModel, size: int = 400, renderer: Renderer | None = None):
    """RGB (H, W, 3) uint8: 2x2 views plus a legend strip."""
    r = renderer or Renderer()
    centre = model.mesh.bounds.mean(axis=0)
    radius = float(np.linalg.norm(model.mesh.extents)) / 2
    f = size * 1.1
    cam = Camera.from_fxfy(f, f, (size - 1) / 2, (size - 1) / 2, size, size)
    dist = radius * f / (0.42 * size)
    uid = r.bodies_for([model])[0]
    r.set_colors(uid, [color_for(i)[:3] / 255.0 for i in range(len(model.parts))])
    views = []
    for d, name in zip(VIEW_DIRS, VIEW_NAMES, strict=True):
        d = np.asarray(d) / np.linalg.norm(d)
        T_cam_obj = inv_T(look_at(centre + dist * d, centre))
        r.set_pose(uid, T_cam_obj)
        out = r.render(cam, np.eye(4), [uid], Light(direction=tuple(d + [0, 0, 0.5]),
                                                    ambient=0.55, diffuse=0.6))
        img = np.where(out.instance[..., None] > 0, out.rgb, 255).astype(np.uint8).copy()
        for part in model.parts:
            ext = float(np.linalg.norm(part.mesh.extents))
            _draw_frame(img, T_cam_obj @ part.T_obj_part, cam.K, max(0.25 * ext, 0.2 * radius))
        cv2.putText(img, name, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (60, 60, 60), 1,
                    cv2.LINE_AA)
        views.append(img)
    r.set_colors(uid, [p.color for p in model.parts])
    r.set_pose(uid, None)
    canvas = grid(views, 2)
    font, scale, line_h = cv2.FONT_HERSHEY_SIMPLEX, 0.5, 22
    head = (f"{model.name} (id {model.id})  {Path(model.mesh_path).name}  "
            f"{len(model.mesh.faces)} faces  frames: x red, y green, z blue")
    lines = [f"part {p.id} {p.name}: {p.spec.affordance}  {len(p.face_ids)} faces"
             f"  centre of mass ({p.com_method})" for p in model.parts]
    # the legend is never cut: the picture widens to its longest line
    need = max([8 + cv2.getTextSize(head, font, scale, 1)[0][0]] +
               [32 + cv2.getTextSize(t, font, scale, 1)[0][0] for t in lines]) + 8
    width = max(canvas.shape[1], need)
    canvas = np.pad(canvas, ((0, 0), (0, width - canvas.shape[1]), (0, 0)), constant_values=255)
    legend = np.full((line_h * (len(model.parts) + 2), width, 3), 255, np.uint8)
    cv2.putText(legend, head, (8, 16), font, scale, (0, 0, 0), 1, cv2.LINE_AA)
    for i, text in enumerate(lines):
        y = line_h * (i + 2) - 6
        cv2.rectangle(legend, (8, y - 12), (24, y + 2), tuple(int(c) for c in color_for(i)), -1)
        cv2.putText(legend, text, (32, y), font, scale, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([canvas, legend], axis=0)


def write_preview(model: ObjectModel, out: Path, size: int = 400) -> Path:
    """The preview as a PNG at `out`: never over the spec or mesh it shows, nor in the
    mesh's folder (its texture images), checked before drawing."""
    from datagen.outdir import check_output_file

    if Path(out).suffix.lower() != ".png":
        raise InputError("--out must name a .png file", out)
    check_output_file(Path(out), inputs=model.files, datasets=(model.mesh_path.parent,))
    write_png(Path(out), render_preview(model, size)[..., ::-1])
    return Path(out)


def export_specs(specs: Sequence[Path], models: Sequence[Path], out: Path) -> list[Path]:
    """Per spec, `out/<object>/parts.json` and one PLY per part (the part's faces in the
    object frame, metres), for MeshLab, Blender or tests. Each object folder is written
    whole or not at all. Returns the parts.json files."""
    import json

    from datagen.outdir import check_output_folder
    from datagen.outdir import staged_folder as staged
    from datagen.paths import atomic_write_bytes, atomic_write_text, slug

    check_output_folder(Path(out), inputs=tuple(Path(p) for p in (*specs, *models)))
    loaded = [load_object(Path(p), models) for p in specs]  # every spec loads first
    folders: dict[str, str] = {}
    for m, p in zip(loaded, specs, strict=True):  # and no two share a folder, before any
        f = slug(m.name)                           # is written
        if f in folders:
            raise InputError(f"objects {folders[f]!r} and {m.name!r} would both be written "
                             f"to {f}/ (the same name once made a file name)", Path(p))
        folders[f] = m.name
        target = Path(out) / f
        if target.is_symlink() or (target.exists() and (not target.is_dir() or
                                                        any(target.iterdir()))):
            raise InputError(f"{f}/ is not empty: export into another --out", Path(out))
    written = []
    for m in loaded:
        with staged(Path(out) / slug(m.name)) as tmp:
            parts = []
            for part in m.parts:
                name = f"part_{part.id:02d}_{slug(part.name)}.ply"
                data = part.mesh.export(file_type="ply")
                atomic_write_bytes(tmp / name, data if isinstance(data, bytes) else
                                   str(data).encode())
                parts.append({"id": part.id, "name": part.name,
                              "affordance": part.spec.affordance,
                              "affordance_id": part.affordance_id, "file": name,
                              "faces": len(part.face_ids), "com_method": part.com_method,
                              "T_obj_part": [[float(v) for v in row] for row in part.T_obj_part]})
            info = {"object": m.name, "id": m.id, "spec": m.spec_path.name,
                    "mesh": str(m.mesh_path), "digest": m.digest,
                    "units": "metres; 4x4 transforms; PLY vertices in the object frame",
                    "parts": parts}
            atomic_write_text(tmp / "parts.json", json.dumps(info, indent=1))
        written.append(Path(out) / slug(m.name) / "parts.json")
    return written
