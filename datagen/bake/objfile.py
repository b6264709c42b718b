"""A baked model on disk: a Wavefront OBJ with one texture coordinate per vertex, its .mtl
naming the texture (`map_Kd`), the texture PNG and the `<texture stem>_observed.png`
sidecar (255: a frame saw the texel; 0: filled from its neighbours). trimesh, Blender,
pybullet (tinyobjloader) and datagen's own loader read it as it is."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datagen.io.images import write_png
from datagen.paths import atomic_write_text

MATERIAL = "baked"


@dataclass(frozen=True)
class BakedFiles:
    mesh: Path
    mtl: Path
    texture: Path
    observed: Path


def files_for(mesh_path: Path) -> BakedFiles:
    """The files of a baked model written as `mesh_path` (its suffix becomes .obj)."""
    p = Path(mesh_path).with_suffix(".obj")
    return BakedFiles(p, p.with_suffix(".mtl"), p.with_suffix(".png"),
                      p.with_name(f"{p.stem}_observed.png"))


def write_baked(files: BakedFiles, vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray,
                texture_rgb: np.ndarray, observed: np.ndarray, note: str) -> None:
    """Write the four files (each atomically). `vertices` in the input mesh's own units and
    frame; vertex normals from the geometry (area-weighted)."""
    import trimesh

    V = np.asarray(vertices, np.float64)
    F = np.asarray(faces, np.int64)
    n = trimesh.Trimesh(V, F, process=False).vertex_normals
    lines = [f"# {note}", f"mtllib {files.mtl.name}", f"o {files.mesh.stem}"]
    lines += [f"v {a:.9g} {b:.9g} {c:.9g}" for a, b, c in V]
    lines += [f"vt {a:.7f} {b:.7f}" for a, b in np.asarray(uv, np.float64)]
    lines += [f"vn {a:.6f} {b:.6f} {c:.6f}" for a, b, c in n]
    lines += [f"usemtl {MATERIAL}", "s 1"]
    f1 = F + 1
    lines += [f"f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}" for a, b, c in f1]
    mtl = (f"# {note}\nnewmtl {MATERIAL}\nKa 0.000000 0.000000 0.000000\n"
           "Kd 1.000000 1.000000 1.000000\nKs 0.000000 0.000000 0.000000\nNs 10.000000\n"
           f"d 1.000000\nillum 1\nmap_Kd {files.texture.name}\n")
    write_png(files.texture, np.ascontiguousarray(texture_rgb[..., ::-1]))
    write_png(files.observed, np.where(observed, 255, 0).astype(np.uint8))
    atomic_write_text(files.mtl, mtl)
    atomic_write_text(files.mesh, "\n".join(lines) + "\n")


def sample_texture(image_rgb: np.ndarray, uv: np.ndarray, nearest: bool = False
                   ) -> np.ndarray:
    """The texture at texture coordinates `uv` (n, 2): bilinear (or nearest) between texel
    centres, u = (c + 0.5)/W, v = 1 − (r + 0.5)/H, wrapping as a renderer does."""
    import cv2

    h, w = image_rgb.shape[:2]
    x = np.asarray(uv[:, 0], np.float64) * w - 0.5
    y = (1.0 - np.asarray(uv[:, 1], np.float64)) * h - 0.5
    n = len(x)
    img = np.ascontiguousarray(image_rgb)
    if n == 0:
        return np.zeros((0,) + img.shape[2:], img.dtype)
    row = 4096
    rows = -(-n // row)
    mx = np.zeros(rows * row, np.float32)
    my = np.zeros(rows * row, np.float32)
    mx[:n], my[:n] = x, y
    out = cv2.remap(img, mx.reshape(rows, row), my.reshape(rows, row),
                    cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_WRAP)
    return out.reshape((rows * row,) + img.shape[2:])[:n]
