"""Regenerate the shipped procedural meshes (deterministic; run: python meshes/make_meshes.py).

Tools follow the ARL AffPose household objects at real-world size (metres). Frame of every
tool: long axis +x (handle at low x, working end at high x), y across, z up; origin at the
bounding-box centre. Every component is a closed surface, so each mesh is watertight and each
part made of whole components has a volume centre of mass.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

OUT = Path(__file__).resolve().parent
MAX_EDGE = 0.008  # metres; fine triangles make face-centroid part selection follow the geometry
# Components are separated by a 0.2 mm gap (invisible at any working distance) so that they share
# no vertices: each stays a closed surface, and so does every part made of whole components.
GAP = 0.0002


def _cyl_x(radius: float, x0: float, x1: float, sections: int = 32) -> trimesh.Trimesh:
    """Closed cylinder along x from x0 to x1."""
    m = trimesh.creation.cylinder(radius=radius, height=x1 - x0, sections=sections)
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    m.apply_translation([(x0 + x1) / 2, 0, 0])
    return m


def _box(extents: tuple[float, float, float], centre: tuple[float, float, float]):
    m = trimesh.creation.box(extents=extents)
    m.apply_translation(centre)
    return m


def _finish(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    mesh = trimesh.util.concatenate(parts)
    mesh = mesh.subdivide_to_size(MAX_EDGE, max_iter=12)
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    return mesh


def mallet() -> trimesh.Trimesh:
    head = trimesh.creation.cylinder(radius=0.032, height=0.12, sections=40)
    head.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    head.apply_translation([0.25 + GAP + 0.032, 0, 0])
    return _finish([_cyl_x(0.012, 0.0, 0.25), head])


def spatula() -> trimesh.Trimesh:
    neck = _box((0.02, 0.012, 0.004), (0.20 + GAP + 0.01, 0, 0))
    blade = _box((0.11, 0.075, 0.004), (0.22 + 2 * GAP + 0.055, 0, 0))
    return _finish([_cyl_x(0.011, 0.0, 0.20), neck, blade])


def wooden_spoon() -> trimesh.Trimesh:
    bowl = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    bowl.apply_scale([0.035, 0.025, 0.009])
    bowl.apply_translation([0.22 + GAP + 0.035, 0, 0])
    return _finish([_cyl_x(0.007, 0.0, 0.22, sections=24), bowl])


def screwdriver() -> trimesh.Trimesh:
    tip = trimesh.creation.cone(radius=0.003, height=0.008, sections=16)
    tip.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    tip.apply_translation([0.20 + GAP, 0, 0])
    return _finish(
        [_cyl_x(0.015, 0.0, 0.10), _cyl_x(0.003, 0.10 + GAP, 0.20, sections=16), tip]
    )


def garden_shovel() -> trimesh.Trimesh:
    # A trowel blade: a tapered plate, widest near the neck, pointed at the tip, slightly dished.
    x0, x1 = 0.17 + GAP, 0.31
    pts = []
    for x, half_w in [(x0, 0.04), (x0 + 0.08, 0.042), (x1, 0.004)]:
        for y in (-half_w, half_w):
            for z in (-0.0015, 0.0015):
                pts.append([x, y, z + 0.012 * (abs(y) / 0.042) ** 2])
    blade = trimesh.convex.convex_hull(np.array(pts))
    return _finish([_cyl_x(0.016, 0.0, 0.13), _cyl_x(0.005, 0.13 + GAP, 0.17, sections=16), blade])


def distractors() -> dict[str, trimesh.Trimesh]:
    return {
        "box": trimesh.creation.box(extents=(0.06, 0.04, 0.03)),
        "cylinder": trimesh.creation.cylinder(radius=0.025, height=0.08, sections=32),
        "sphere": trimesh.creation.icosphere(subdivisions=3, radius=0.03),
        "cone": trimesh.creation.cone(radius=0.03, height=0.06, sections=32),
        "capsule": trimesh.creation.capsule(radius=0.015, height=0.06, count=[16, 16]),
        "torus": trimesh.creation.torus(major_radius=0.03, minor_radius=0.01),
    }


def _cable(seed: int, length: float, radius: float = 0.0035) -> trimesh.Trimesh:
    """A cable lying loose: overlapping capsules along a smooth random curve in the plane,
    each a convex component of its own (so physics needs no decomposition)."""
    rng = np.random.default_rng(seed)
    n = int(length / 0.03)
    heading = np.cumsum(rng.normal(0, 0.35, n))
    pts = np.cumsum(0.03 * np.stack([np.cos(heading), np.sin(heading)], 1), 0)
    parts = []
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        seg = trimesh.creation.capsule(radius=radius, height=float(np.linalg.norm(b - a)),
                                       count=[8, 8])
        seg.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
        seg.apply_transform(trimesh.transformations.rotation_matrix(
            float(np.arctan2(*(b - a)[::-1])), [0, 0, 1]))
        seg.apply_translation([*(a + b) / 2, 0])
        parts.append(seg)
    mesh = trimesh.util.concatenate(parts)
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    return mesh


def _rock(seed: int, size: tuple[float, float, float]) -> trimesh.Trimesh:
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(40, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    pts *= rng.uniform(0.7, 1.0, (40, 1)) * np.asarray(size) / 2
    return trimesh.convex.convex_hull(pts)


def clutter() -> dict[str, trimesh.Trimesh]:
    """Unlabelled things that lie on real tables: flat slabs (books, a keyboard, a phone),
    cables, cups, boxes and irregular stones. Every component convex."""
    def cup(r: float, h: float) -> trimesh.Trimesh:
        body = trimesh.creation.cylinder(radius=r, height=h, sections=32)
        handle = _box((0.012, 0.01, 0.6 * h), (r + 0.006 + GAP, 0, 0))
        return trimesh.util.concatenate([body, handle])

    def keyboard() -> trimesh.Trimesh:
        base = _box((0.44, 0.14, 0.018), (0, 0, 0))
        keys = _box((0.40, 0.11, 0.008), (0, -0.005, 0.009 + GAP + 0.004))
        return trimesh.util.concatenate([base, keys])

    def monitor() -> trimesh.Trimesh:
        # a 22" desk monitor, its screen towards -y: the panel (bezel and back), the
        # screen's glass a separate 3 mm slab in front of it (its own part: MONITOR_PARTS in
        # datagen/scene/world.py selects it), a neck behind the panel and a foot
        panel = _box((0.50, 0.04, 0.30), (0, 0, 0.25))
        screen = _box((0.472, 0.003, 0.272), (0, -0.02 - GAP - 0.0015, 0.25))
        neck = _box((0.06, 0.02, 0.235), (0, 0.02 + GAP + 0.01, 0.015 + GAP + 0.1175))
        foot = _box((0.24, 0.19, 0.015), (0, 0.035, 0.0075))
        mesh = trimesh.util.concatenate([panel, screen, neck, foot])
        mesh.apply_translation(-mesh.bounds.mean(axis=0))
        return mesh

    def bottle() -> trimesh.Trimesh:
        body = trimesh.creation.cylinder(radius=0.032, height=0.17, sections=32)
        neck = trimesh.creation.cylinder(radius=0.013, height=0.05, sections=24)
        neck.apply_translation([0, 0, 0.085 + GAP + 0.025])
        return trimesh.util.concatenate([body, neck])

    return {
        "book": trimesh.creation.box(extents=(0.24, 0.17, 0.03)),
        "book_thick": trimesh.creation.box(extents=(0.30, 0.22, 0.05)),
        "notebook": trimesh.creation.box(extents=(0.21, 0.15, 0.012)),
        "magazine": trimesh.creation.box(extents=(0.28, 0.21, 0.006)),
        "keyboard": keyboard(),
        "phone": trimesh.creation.box(extents=(0.15, 0.075, 0.009)),
        "remote": trimesh.creation.box(extents=(0.2, 0.05, 0.022)),
        "cable": _cable(1, 0.6),
        "cable_long": _cable(2, 0.9, 0.0045),
        "cup": cup(0.04, 0.095),
        "tumbler": trimesh.creation.cylinder(radius=0.035, height=0.12, sections=32),
        "bottle": bottle(),
        "monitor": monitor(),
        "carton": trimesh.creation.box(extents=(0.16, 0.11, 0.07)),
        "tall_box": trimesh.creation.box(extents=(0.08, 0.06, 0.22)),
        "stone": _rock(3, (0.09, 0.07, 0.05)),
        "stone_flat": _rock(4, (0.14, 0.10, 0.035)),
    }


def main() -> None:
    tools = {
        "mallet": mallet(),
        "spatula": spatula(),
        "wooden_spoon": wooden_spoon(),
        "screwdriver": screwdriver(),
        "garden_shovel": garden_shovel(),
    }
    for group, meshes in (("tools", tools), ("distractors", distractors()),
                          ("clutter", clutter())):
        (OUT / group).mkdir(exist_ok=True)
        for name, mesh in meshes.items():
            assert mesh.is_watertight, name
            assert mesh.body_count == len(mesh.split(only_watertight=True)), name
            path = OUT / group / f"{name}.obj"
            path.write_text(trimesh.exchange.obj.export_obj(mesh, include_normals=False,
                                                            digits=6, header=None))
            print(f"{path.relative_to(OUT.parent)}: {len(mesh.faces)} faces, "
                  f"extents {np.round(mesh.extents * 1000).astype(int).tolist()} mm")


if __name__ == "__main__":
    main()
