"""The recorded scene (`recorded.RecordedScene`) as pybullet draws it: files for its
surfaces and one light for a `shading.Lighting`.

pybullet draws meshes from OBJ files with both renderers (the EGL plugin does not draw
in-memory vertices: with pybullet 3.2.7 `createMultiBody` of a
`createVisualShape(GEOM_MESH, vertices=, indices=)` shape crashes the process once the
plugin is loaded, after "issue extracting mesh from COLLADA/STL file") and takes a
surface's texture from the OBJ's MTL (`map_Kd`; a texture set on a body with
`changeVisualShape` lands on other bodies with EGL); it keeps every mesh and texture it has
read under its file name for the life of the process. So the files are content-addressed
(`SceneFiles`): a name is the digest of what is in it, and the same name always holds the
same bytes. A mesh's geometry and UVs recur in every scene (the UVs of a box-mapped
material do not depend on the scene's material), so their OBJ text is kept and only its
first line, the MTL, changes. Translation:

- a material with a UV-mapped image (a mesh's `map_Kd`, a baked texture): the image as the
  texture, by the mesh's own UVs; a colour other than white is multiplied into it (in
  linear light);
- a box-mapped material (the procedural room materials, DR patterns, photos; metric
  coordinates across the dominant axis of the face normal, mirrored beyond the image) is
  baked once per scene into an image of the window its surfaces cover (`bake_box`), and
  the surfaces get UVs into that window: the texels are the ray caster's own albedo there;
- a plain colour: `rgbaColor` (display values);
- back faces: pybullet culls them, so an open surface (a scan with holes, a part cut out of
  a mesh) gets each face both ways round; faces without vertex normals are flat.

Lights (`fit_light`): pybullet has one directional light per image. The scene's lights
become one: its direction is the irradiance-weighted mean direction from the scene's
centre to the lights; each light's irradiance there counts along that direction by the
cosine between them, and the rest of it (half) joins the ambient term. TinyRenderer shades
8-bit values as colour x (ambient + diffuse x cos) x light colour; `ka` and `kd` are set so
that, after the per-channel gain applied in linear light, a surface facing the light and
one facing away get the ray caster's irradiance. The EGL plugin honours only the direction
and the shadow flag (its ambient and diffuse weights are fixed), so there only the gain is
fitted.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from datagen.render.lighting import Light, from_linear
from datagen.render.materials import Material, to_linear
from datagen.render.recorded import Surface, box_axes
from datagen.render.shading import Lighting

#: the longest side of a baked texture (pixels); a box-mapped material is baked at its own
#: density up to this (a 1.2 m table at 600 px/m: 720 px)
BAKE_MAX = 1024
#: the longest side of a mesh's own texture as pybullet gets it (pixels)
TEXTURE_MAX = 2048
#: OBJ texts of geometries kept in memory (a scene's new texture needs a new OBJ file)
TEXT_CACHE = 96
#: EGL's fixed shading of a white surface, linear light, at cos 1 and cos 0 to its light
#: (measured on llvmpipe: x 1.0 at cos 1, 0.92 at cos 0.7, 0.65 at cos -0.17, 0.5 facing
#: away, in 8-bit values; it also adds a white highlight)
EGL_SHADE = (1.0, 0.5)


@dataclass(frozen=True)
class Placed:
    """One surface as a pybullet body: its OBJ file (geometry, UVs, the MTL naming the
    texture), texture file (or None), display colour, pose (position, quaternion x, y, z,
    w) and tag."""

    obj: str
    texture: str | None
    rgba: tuple[float, float, float, float]
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    tag: int

    @property
    def files(self) -> tuple[str, ...]:
        """Every file pybullet reads for it (the OBJ, its MTL, the texture)."""
        if self.texture is None:
            return (self.obj,)
        return (self.obj, f"m{_digest(self.texture)}.mtl", self.texture)


def _digest(*parts: bytes | str) -> str:
    h = hashlib.blake2b(digest_size=12)
    for p in parts:
        h.update(p.encode() if isinstance(p, str) else p)
        h.update(b"|")
    return h.hexdigest()


def _array_bytes(a: np.ndarray | None) -> bytes:
    if a is None:
        return b"none"
    a = np.ascontiguousarray(a)
    return str(a.shape).encode() + a.dtype.str.encode() + a.tobytes()


def display_rgba(material: Material) -> tuple[float, float, float, float]:
    """The material's base colour as pybullet's `rgbaColor` (display values 0..1)."""
    c = from_linear(np.asarray(material.color, np.float32)).astype(np.float64) / 255.0
    return (float(c[0]), float(c[1]), float(c[2]), 1.0)


def bake_box(material: Material, lo: tuple[float, float], size: float, px: int
             ) -> np.ndarray:
    """(px, px, 3) uint8 display values of box-mapped `material` over the square window of
    metric coordinates [lo, lo + size] (first axis along image columns, second along rows
    from the top), sampled as `Material.albedo` samples it (bilinear, mirrored beyond the
    image), times the material's colour."""
    assert material.image is not None
    h, w = material.image.shape[:2]
    c = lo[0] + (np.arange(px, dtype=np.float32) + 0.5) * np.float32(size / px)
    r = lo[1] + (np.arange(px, dtype=np.float32) + 0.5) * np.float32(size / px)
    mx = np.broadcast_to(c[None, :] * np.float32(material.px_per_m) + w / 2, (px, px))
    my = np.broadcast_to(r[:, None] * np.float32(material.px_per_m) + h / 2, (px, px))
    tex = cv2.remap(material.image, np.ascontiguousarray(mx, np.float32),
                    np.ascontiguousarray(my, np.float32), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REFLECT_101)
    return _tinted(tex, material)


def _tinted(image: np.ndarray, material: Material) -> np.ndarray:
    """The image times the material's colour (linear light), display values."""
    if tuple(material.color) == (1.0, 1.0, 1.0):
        return np.ascontiguousarray(image[..., :3], np.uint8)
    return from_linear(to_linear(image[..., :3]) * np.asarray(material.color, np.float32))


def obj_text(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None,
             uv: np.ndarray | None, corner_uv: bool, two_sided: bool) -> str:
    """An OBJ of a triangle mesh (local frame, metres): vertex normals or flat faces, UVs
    per vertex or per corner (`corner_uv`: uv is (3F, 2)), faces also wound the other way
    round (`two_sided`, with the normals turned)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    if normals is None:  # flat: one normal per face
        tri = v[f]
        nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
        nrm, inverse = np.unique(nrm, axis=0, return_inverse=True)  # each value once
        n_idx = np.repeat(inverse.reshape(-1)[:, None], 3, 1)
    else:
        nrm = np.asarray(normals, np.float64)
        n_idx = f
    t_idx = None
    uvs = None
    if uv is not None:
        uvs = np.asarray(uv, np.float64)
        t_idx = f
        if corner_uv:  # the corners' UVs, each distinct value once (a third of the lines
            # of a closed mesh's; pybullet's vertices are per corner: the same image)
            uvs, inverse = np.unique(uvs, axis=0, return_inverse=True)
            t_idx = inverse.reshape(-1, 3)
    out = [("v %.6f %.6f %.6f\n" * len(v)) % tuple(v.ravel())]
    k = len(nrm)
    both = np.vstack([nrm, -nrm]) if two_sided else nrm
    out.append(("vn %.5f %.5f %.5f\n" * len(both)) % tuple(both.ravel()))
    if uvs is not None:
        out.append(("vt %.6f %.6f\n" * len(uvs)) % tuple(uvs.ravel()))
    fronts = [(f, n_idx, t_idx)]
    if two_sided:
        fronts.append((f[:, ::-1], n_idx[:, ::-1] + k, None if t_idx is None else t_idx[:, ::-1]))
    for ff, nn, tt in fronts:
        if tt is None:
            idx = np.stack([ff + 1, nn + 1], 2).reshape(len(ff), 6)
            out.append(("f %d//%d %d//%d %d//%d\n" * len(ff)) % tuple(idx.ravel()))
        else:
            idx = np.stack([ff + 1, tt + 1, nn + 1], 2).reshape(len(ff), 9)
            out.append(("f %d/%d/%d %d/%d/%d %d/%d/%d\n" * len(ff)) % tuple(idx.ravel()))
    return "".join(out)


def _closed(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Every edge shared by exactly two faces, after merging vertices at the same place
    (a closed surface shows no back face)."""
    import trimesh

    m = trimesh.Trimesh(vertices, faces, process=True)  # merges the seams of UV islands
    return bool(m.is_watertight)


class SceneFiles:
    """Content-addressed OBJ, MTL and texture files in `root` (one worker's folder).

    `placed(surfaces)` writes what a scene needs (what exists is kept) and forgets files
    no scene used in the last `keep` scenes (`sweep`)."""

    def __init__(self, root: Path, keep: int = 8) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.keep = keep
        self._used: dict[str, int] = {}  # file name -> last scene that used it
        self._scene = 0
        self._closed: dict[str, bool] = {}  # geometry digest -> closed surface
        self._text: dict[str, str] = {}  # (geometry, UVs) digest -> OBJ text, recent last

    def _write(self, name: str, data: bytes | str | np.ndarray) -> str:
        self._used[name] = self._scene
        path = self.root / name
        if not path.exists():
            tmp = self.root / f".tmp-{os.getpid()}-{name}"
            if isinstance(data, np.ndarray):  # RGB uint8 -> BMP (fast to write and read)
                ok = cv2.imwrite(str(tmp.with_suffix(".bmp")), data[..., ::-1])
                assert ok, "BMP writer missing"
                tmp = tmp.with_suffix(".bmp")
            else:
                tmp.write_bytes(data.encode() if isinstance(data, str) else data)
            os.replace(tmp, path)
        return name

    def texture(self, image: np.ndarray, cap: int = TEXTURE_MAX) -> str:
        h, w = image.shape[:2]
        s = min(1.0, cap / max(h, w))  # pybullet keeps every texture it reads
        # the EGL plugin uploads RGB rows as if 4-byte aligned: other widths come out sheared
        size = (max(4, round(w * s / 4) * 4), max(1, round(h * s)))
        if size != (w, h):
            image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        return self._write(f"t{_digest(_array_bytes(image))}.bmp", image)

    def _mtl(self, texture: str) -> str:
        name = f"m{_digest(texture)}.mtl"
        return self._write(name, f"newmtl m\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nmap_Kd {texture}\n")

    def mesh(self, s: Surface, uv: np.ndarray | None, corner_uv: bool,
             texture: str | None) -> str:
        """The OBJ of a surface's geometry with these UVs and texture (its MTL: the EGL
        plugin applies a texture set on a body to the wrong bodies). The geometry's text
        is kept: a model's part meshes and the UVs of its box-mapped windows recur in
        every scene, with other textures."""
        geo = _digest(_array_bytes(s.vertices), _array_bytes(s.faces),
                      _array_bytes(s.vertex_normals))
        key = _digest(geo, _array_bytes(uv))
        mtl = None if texture is None else self._mtl(texture)
        name = f"o{_digest(key, str(mtl))}.obj"
        self._used[name] = self._scene
        if (self.root / name).exists():
            return name
        text = self._text.pop(key, None)
        if text is None:
            if geo not in self._closed:
                self._closed[geo] = _closed(np.asarray(s.vertices), np.asarray(s.faces))
            text = obj_text(s.vertices, s.faces, s.vertex_normals, uv, corner_uv,
                            not self._closed[geo])
        self._text[key] = text  # most recent last
        while len(self._text) > TEXT_CACHE:
            del self._text[next(iter(self._text))]
        head = f"mtllib {mtl}\nusemtl m\n" if mtl else ""
        return self._write(name, head + text)

    def placed(self, surfaces: Sequence[Surface]) -> list[Placed]:
        """Every surface as a body to create, writing the files it needs."""
        from datagen.geometry.se3 import quat_xyzw_from_R

        self._scene += 1
        windows = _box_windows(surfaces)
        baked: dict[int, str] = {}
        out = []
        for s in surfaces:
            m = s.material
            uv, corner, tex = None, False, None
            if m.image is not None and m.mapping == "uv" and s.uv is not None:
                uv, tex = np.asarray(s.uv, np.float64), self.texture(_tinted(m.image, m))
            elif m.image is not None:  # box mapping, baked into the window of its surfaces
                lo, size = windows[id(m)]
                if id(m) not in baked:
                    n = int(np.clip(np.ceil(size * m.px_per_m / 4) * 4, 8, BAKE_MAX))
                    baked[id(m)] = self.texture(bake_box(m, lo, size, n), BAKE_MAX)
                tex = baked[id(m)]
                a, b = box_axes(np.asarray(s.vertices, np.float64), np.asarray(s.faces))
                uv = np.stack([(a - lo[0]) / size, 1.0 - (b - lo[1]) / size], 1)
                corner = True
            T = s.T_world_local
            q = quat_xyzw_from_R(T[:3, :3])
            out.append(Placed(self.mesh(s, uv, corner, tex), tex,
                              (1.0, 1.0, 1.0, 1.0) if tex else display_rgba(m),
                              (float(T[0, 3]), float(T[1, 3]), float(T[2, 3])),
                              (float(q[0]), float(q[1]), float(q[2]), float(q[3])), int(s.tag)))
        self.sweep()
        return out

    def sweep(self) -> None:
        """Remove the files no scene used in the last `keep` scenes."""
        old = [n for n, k in self._used.items() if self._scene - k >= self.keep]
        for n in old:
            (self.root / n).unlink(missing_ok=True)
            del self._used[n]


def _box_windows(surfaces: Sequence[Surface]) -> dict[int, tuple[tuple[float, float], float]]:
    """Per box-mapped material (by id): the square of metric coordinates (lower corner,
    side) that its surfaces' corners cover, a texel of margin around it."""
    spans: dict[int, list[np.ndarray]] = {}
    for s in surfaces:
        m = s.material
        if m.image is None or (m.mapping == "uv" and s.uv is not None):
            continue
        a, b = box_axes(np.asarray(s.vertices, np.float64), np.asarray(s.faces))
        spans.setdefault(id(m), []).append(np.array([a.min(), b.min(), a.max(), b.max()]))
    out = {}
    for k, boxes in spans.items():
        bb = np.array(boxes)
        lo = bb[:, :2].min(0)
        size = float(max((bb[:, 2:].max(0) - lo).max(), 1e-3))
        margin = size / BAKE_MAX
        out[k] = ((float(lo[0] - margin), float(lo[1] - margin)), size + 2 * margin)
    return out


def fit_light(lighting: Lighting, centre: np.ndarray, egl: bool, shadows: bool = True
              ) -> tuple[Light, np.ndarray]:
    """pybullet's one light for `lighting` seen from the scene's `centre` (world), and the
    per-channel gain (linear light) to apply to the image after it (module docstring)."""
    amb = np.asarray(lighting.ambient, np.float64)
    dirs, irr = [], []
    for li in lighting.lights:
        L = np.asarray(li.position, np.float64) - centre
        d = max(float(np.linalg.norm(L)), 1e-6)
        w = min((li.reference_m / d) ** 2, 4.0)  # as the ray caster's falloff
        dirs.append(L / d)
        irr.append(np.asarray(li.color, np.float64) * li.intensity * w)
    E = np.zeros(3)
    direction = np.array([0.0, 0.0, 1.0])
    if dirs:
        lum = np.array([e @ (0.2126, 0.7152, 0.0722) for e in irr])
        mean = (np.array(dirs) * lum[:, None]).sum(0)
        if np.linalg.norm(mean) > 1e-9:
            direction = mean / np.linalg.norm(mean)
        for d, e in zip(dirs, irr, strict=True):
            c = max(float(d @ direction), 0.0)
            E += e * c
            amb = amb + 0.5 * e * (1.0 - c)
    amb = np.maximum(amb, 1e-4)
    exposure = float(lighting.exposure)
    dist = float(np.median([np.linalg.norm(np.asarray(li.position) - centre)
                            for li in lighting.lights])) if lighting.lights else 2.0
    if egl:  # the plugin's own shading: the gain nearest the target at cos 1 and cos 0
        s1, s0 = EGL_SHADE
        gain = exposure * (s1 * (amb + E) + s0 * amb) / (s1 ** 2 + s0 ** 2)
        return Light(tuple(direction), distance=dist, shadow=shadows), gain.astype(np.float32)
    # TinyRenderer, 8-bit: value = albedo x (ka + kd cos) x colour; linear ~ value ** 2.2.
    # With ka + kd = 1: ka ** 2.2 g = A and g = A + E per channel, ka from the luminance
    y = np.array([0.2126, 0.7152, 0.0722])
    ka = float((amb @ y / ((amb + E) @ y)) ** (1 / 2.2))
    gain = exposure * (amb + E)
    return (Light(tuple(direction), (1.0, 1.0, 1.0), dist, ka, 1.0 - ka, 0.0, shadows),
            gain.astype(np.float32))
