"""What a rendered scene looks like: materials of objects, distractors and the room, and the
shading scene built from them (datagen.render.shading).

PR: objects in their own materials — the mesh's texture image where it has one, else the
spec's colours (a procedural tool's wooden handle and metal head are materials of the real
tool) or the object's `material` — never label colours; a room made per scene from
seamless metric materials (a table of wood, laminate, brushed metal, cloth, a speckled
desk or a plain board; a floor of tiles, planks, carpet or painted concrete; painted
walls) or from the user's `--textures` photos.
DR (Tobin et al. 2017, Tremblay et al. 2018): every object, distractor and support gets a
random colour or a pattern image made for that scene; textured objects keep their texture
half of the time.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from datagen.render import details
from datagen.render.materials import (
    PR_SURFACES,
    Material,
    random_pattern,
    solid,
    surface,
    textured,
)
from datagen.render.shading import ShadeScene, box_mesh
from datagen.specs.load import ObjectModel

#: display colours of painted walls and plastic bins (PR)
WALL_TONES = ((0.82, 0.80, 0.74), (0.75, 0.78, 0.80), (0.85, 0.82, 0.70), (0.70, 0.72, 0.66),
              (0.88, 0.86, 0.84), (0.62, 0.66, 0.70))
BIN_TONES = ((0.20, 0.38, 0.70), (0.30, 0.30, 0.32), (0.70, 0.15, 0.12), (0.15, 0.50, 0.30),
             (0.85, 0.85, 0.82), (0.90, 0.60, 0.10))
TABLES = ("wood", "laminate", "metal", "fabric", "painted", "speckled", "speckled", "melamine",
          "melamine")
FLOORS = ("tiles", "wood", "laminate", "painted", "carpet", "carpet", "carpet")
#: every surface kind a PR room draws from
SURFACES = {**PR_SURFACES, **details.DETAIL_SURFACES}
#: the roles of environment boxes (datagen.scene.environments), one material each per scene
ROLES = ("support", "floor", "wall", "furniture", "box")
KINDS = {"support": TABLES, "floor": FLOORS, "furniture": ("wood", "laminate", "painted", "metal")}


@dataclass
class _PartMesh:
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray  # per vertex, creased at sharp edges
    uv: np.ndarray | None
    image: np.ndarray | None  # the mesh's own texture (RGB uint8), if any


_MESHES: dict[str, list[_PartMesh]] = {}  # per worker, by model digest


def part_meshes(model: ObjectModel) -> list[_PartMesh]:
    """The parts as shading meshes: textured parts keep their UVs and image; untextured
    ones get normals split at edges sharper than 35 degrees (a cylinder's cap stays flat)."""
    if model.digest in _MESHES:
        return _MESHES[model.digest]
    out = []
    for part in model.parts:
        m = part.mesh
        mat = getattr(getattr(m, "visual", None), "material", None)
        image = getattr(mat, "image", None)
        uv = getattr(m.visual, "uv", None)
        if image is not None and uv is not None and len(uv) == len(m.vertices):
            out.append(_PartMesh(np.asarray(m.vertices), np.asarray(m.faces),
                                 np.asarray(m.vertex_normals), np.asarray(uv),
                                 np.asarray(image.convert("RGB"))))
            continue
        import trimesh

        plain = trimesh.Trimesh(m.vertices, m.faces, process=False)
        sm = trimesh.graph.smooth_shade(plain, angle=np.radians(35), facet_minarea=None)
        out.append(_PartMesh(np.asarray(sm.vertices), np.asarray(sm.faces),
                             np.asarray(sm.vertex_normals), None, None))
    if len(_MESHES) > 64:
        _MESHES.clear()
    _MESHES[model.digest] = out
    return out


def pr_materials(model: ObjectModel) -> list[Material]:
    """One material per part: the texture image, else the part's colour, else the object's."""
    mats = []
    spec = model.spec.material
    for pm, part in zip(part_meshes(model), model.parts, strict=True):
        if pm.image is not None:
            mats.append(textured(pm.image, spec.roughness, spec.specular, "uv", name="texture"))
        else:
            mats.append(solid(model.part_material_color(part.index), spec.roughness,
                              spec.specular, name="spec"))
    return mats


def random_material(rng: np.random.Generator, name: str = "dr") -> Material:
    """A DR material: a random colour (60 %) or a pattern image made now, box-mapped at a
    random scale; random roughness and specular."""
    rough = float(rng.uniform(0.15, 1.0))
    spec = float(rng.uniform(0.0, 0.4))
    if rng.random() < 0.6:
        return solid(rng.uniform(0.03, 1.0, 3), rough, spec, name=f"{name}-colour")
    img = random_pattern(rng, 128, 128)
    return textured(img, rough, spec, "box", float(rng.uniform(300, 3000)), f"{name}-pattern")


def clutter_material(rng: np.random.Generator, model: ObjectModel | None = None,
                     photos: Sequence[np.ndarray] = ()) -> Material:
    """PR: what household things are made of. Clutter of `details.FACES` (keyboard, book,
    magazine, notebook, phone, remote, carton) gets its face printed at 1 mm per pixel
    (covers and pictures from `photos` at times); other things a plain colour of moderate
    saturation (plastic, paper, paint), or wood, metal or cloth, a third of the time."""
    kind = model.name.removeprefix("clutter_") if model is not None else ""
    if model is not None and kind in details.FACES:
        lo, hi = np.min([pm.vertices.min(0) for pm in part_meshes(model)], 0), \
            np.max([pm.vertices.max(0) for pm in part_meshes(model)], 0)
        size = (float(hi[0] - lo[0]), float(hi[1] - lo[1]))
        rough, spec = details.FACES[kind]
        # box mapping runs image rows along +y: seen from above (x right, y up) the image
        # is flipped, so the print reads the right way round
        img = np.ascontiguousarray(details.face_image(kind, rng, size, 1000.0, photos)[::-1])
        return textured(img, rough, spec, "box", 1000.0, f"clutter-{kind}")
    if kind.startswith("cable"):  # cables are black, grey or white plastic
        v = float(rng.choice([0.06, 0.1, 0.35, 0.85]))
        return solid((v, v, v * 1.02), float(rng.uniform(0.3, 0.6)), 0.06, "cable")
    if rng.random() < 1 / 3:
        kind = ("wood", "metal", "fabric")[int(rng.integers(3))]
        return surface(kind, rng, (0.5, 0.5), 400.0)
    import colorsys

    rgb = colorsys.hsv_to_rgb(rng.random(), rng.uniform(0.05, 0.7), rng.uniform(0.12, 0.9))
    return solid(rgb, float(rng.uniform(0.25, 0.9)), float(rng.uniform(0.02, 0.2)), "clutter")


def clutter_materials(rng: np.random.Generator, model: ObjectModel,
                      photos: Sequence[np.ndarray] = ()) -> list[Material]:
    """PR: a material per part of a clutter piece. A monitor (parts screen and body): the
    screen's image (`details.screen`) at 1 mm per pixel on its glass, box-mapped in the
    mesh's x-z plane (the screen faces -y), semi-matte; the body black plastic or, a third
    of the time, silver-grey. Every other piece: `clutter_material` on all its parts."""
    if model.name != "clutter_monitor":
        return [clutter_material(rng, model, photos)] * len(model.parts)
    pms = part_meshes(model)
    lo = np.min([pm.vertices.min(0) for pm in pms], 0)
    hi = np.max([pm.vertices.max(0) for pm in pms], 0)
    px = 1000.0
    # the image covers the mesh's x-z extent centred on its origin, rows up z (box mapping)
    canvas = np.zeros((int(round((hi[2] - lo[2]) * px)) + 2,
                       int(round((hi[0] - lo[0]) * px)) + 2, 3), np.uint8)
    s_lo, s_hi = pms[0].vertices.min(0), pms[0].vertices.max(0)
    img = details.screen(rng, (float(s_hi[0] - s_lo[0]), float(s_hi[2] - s_lo[2])), px)
    x0 = int(round(s_lo[0] * px + canvas.shape[1] / 2))
    z0 = int(round(s_lo[2] * px + canvas.shape[0] / 2))
    h, w = img.shape[:2]
    h, w = min(h, canvas.shape[0] - z0), min(w, canvas.shape[1] - x0)
    canvas[z0:z0 + h, x0:x0 + w] = img[::-1][:h, :w]  # seen from -y: x right, z up
    glass = textured(canvas, float(rng.uniform(0.25, 0.5)), 0.12, "box", px, "monitor-screen")
    v = float(rng.uniform(0.03, 0.08)) if rng.random() < 2 / 3 else float(rng.uniform(0.45, 0.7))
    return [glass, solid((v, v, v * 1.03), float(rng.uniform(0.35, 0.6)), 0.08, "monitor")]


def dr_materials(model: ObjectModel, rng: np.random.Generator) -> list[Material]:
    """DR: textured objects keep their texture half of the time; otherwise the object gets
    one random material (all parts alike: no colour marks a part)."""
    pms = part_meshes(model)
    keep = any(pm.image is not None for pm in pms) and rng.random() < 0.5
    one = random_material(rng)
    return pr_materials(model) if keep else [one] * len(pms)


def add_object(scene: ShadeScene, model: ObjectModel, T_world_obj: np.ndarray,
               materials: Sequence[Material], tag: int = 0) -> None:
    """The object's parts as geometries tagged (tag, part index + 1); tag 0: no labels."""
    for k, (pm, mat) in enumerate(zip(part_meshes(model), materials, strict=True)):
        scene.add(pm.vertices, pm.faces, T_world_obj, mat, pm.uv, pm.normals, tag,
                  k + 1 if tag else 0)


@dataclass(frozen=True)
class EnvBox:
    """A static box of the environment: half extents, pose, role (`ROLES`)."""

    half: tuple[float, float, float]
    T_world: np.ndarray
    role: str


def env_materials(boxes: Sequence[EnvBox], pr: bool, support_kind: str,
                  rng: np.random.Generator, photos: Sequence[np.ndarray] = (),
                  kinds: dict[str, str] | None = None) -> tuple[list[Material], dict]:
    """A material per box (boxes of one role share it) and what was chosen. `kinds`: the
    PR surface kind of some roles (e.g. {"support": "melamine"}; the others drawn)."""
    chosen: dict[str, str] = {}
    by_role: dict[str, Material] = {}
    extent = {r: max((2 * max(b.half) for b in boxes if b.role == r), default=1.0)
              for r in ROLES}

    def photo(role: str) -> Material | None:
        if not photos or rng.random() >= 0.5:
            return None
        k = int(rng.integers(len(photos)))
        chosen[role] = f"photo {k}"
        img = photos[k]
        period = float(rng.uniform(0.3, 1.5))  # metres one photo covers
        return textured(img, float(rng.uniform(0.3, 0.9)), 0.05, "box",
                        max(img.shape[:2]) / period, "photo")

    for role in ROLES:
        if not any(b.role == role for b in boxes):
            continue
        m = photo(role)
        if m is None and not pr:
            m = random_material(rng, f"dr-{role}")
            chosen[role] = m.name
        if m is None and role == "support" and support_kind == "bin":
            bin_tone = BIN_TONES[int(rng.integers(len(BIN_TONES)))]
            m = solid(bin_tone, float(rng.uniform(0.35, 0.7)), 0.08, "plastic")
            chosen[role] = "plastic"
        if m is None:
            pool = KINDS.get(role, ("painted",))
            kind = pool[int(rng.integers(len(pool)))]
            kind = (kinds or {}).get(role, kind)
            tone: np.ndarray | None = np.array(WALL_TONES[int(rng.integers(len(WALL_TONES)))]) \
                if kind == "painted" else None
            if role == "floor" and kind == "painted":
                tone = np.array([0.5, 0.5, 0.5]) * rng.uniform(0.7, 1.2)  # concrete
            if role == "box":  # cardboard
                tone = np.array([0.62, 0.47, 0.32]) * rng.uniform(0.8, 1.15)
            # pixels per metre: 1.7 mm on the table, 3 mm on furniture, 1 cm on floor and
            # walls; 1 mm on a speckled desk and 0.75 mm on a carpet (their grains and
            # loops); a carpet's image covers 1.5 m (box mapping mirrors it beyond: no seam)
            px = {"support": 600.0, "furniture": 300.0, "box": 300.0}.get(role, 100.0)
            px = {"carpet": 1330.0, "speckled": 1000.0}.get(kind, px)
            size = min(extent[role], 1.5) if kind == "carpet" else extent[role]
            m = surface(kind, rng, (size, size), px, tone, SURFACES)
            chosen[role] = kind
            if role == "support" and m.image is not None and rng.random() < 0.5:  # paper
                sheets = int(rng.integers(1, 4))
                m = dataclasses.replace(m, image=details.lay_sheets(
                    m.image, rng, m.px_per_m, sheets))
                chosen[role] = f"{kind}, {sheets} sheet{'s' if sheets > 1 else ''} of paper"
            if role == "box" and m.image is not None:  # cardboard: tape, a shipping label
                m = dataclasses.replace(m, image=details.cardboard_marks(m.image, rng,
                                                                        m.px_per_m))
        by_role[role] = m
    return [by_role[b.role] for b in boxes], chosen


def add_environment(scene: ShadeScene, boxes: Sequence[EnvBox],
                    materials: Sequence[Material]) -> None:
    for b, m in zip(boxes, materials, strict=True):
        v, f = box_mesh(b.half)
        scene.add(v, f, b.T_world, m)


def read_textures(folder: Path | None) -> list[np.ndarray]:
    """The user's photo textures (RGB uint8), at most 1024 px on a side."""
    if folder is None:
        return []
    import cv2

    from datagen.io.images import read_image
    from datagen.scene.textures import photos_in

    out = []
    for p in photos_in(folder):
        img = read_image(p, "texture image")
        s = 1024 / max(img.shape[:2])
        if s < 1:
            img = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
        out.append(np.ascontiguousarray(img[..., ::-1]))
    return out
