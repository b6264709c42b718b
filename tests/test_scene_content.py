"""Scene content of `datagen render`: furniture around the table, unlabelled clutter, the
object pixel share knob; clutter never labelled, never inside a labelled object, and the
same for any worker count and after --resume."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from helpers import tree_digest

from datagen.jobs.render import run_render
from datagen.paths import meshes_dir, specs_dir
from datagen.scene.config import RenderConfig
from datagen.scene.environments import draw_room, environment_boxes
from datagen.scene.physics import Physics, Support
from datagen.scene.world import clutter_models
from datagen.specs.load import load_named

SMALL = dict(scenes=2, views=2, width=240, height=180, objects_per_scene=(3, 4),
             clutter_per_scene=(4, 6))


def _rect_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _footprint(box) -> np.ndarray:  # noqa: ANN001 - EnvBox
    corners = np.array([[x, y, 0] for x in (-1, 1) for y in (-1, 1)]) * np.array(box.half)
    xy = (corners @ box.T_world[:3, :3].T + box.T_world[:3, 3])[:, :2]
    return np.array([*xy.min(0), *xy.max(0)])


@pytest.mark.parametrize("seed", range(6))
def test_furniture_stands_around_the_table_inside_the_room(seed):
    support = Support()
    room = draw_room(support, np.random.default_rng(seed), True)
    x0, y0, x1, y1 = room.table
    sx, sy = support.size
    assert x0 < -sx / 2 and y0 < -sy / 2 and x1 > sx / 2 and y1 > sy / 2  # holds the drop area
    assert room.furniture
    boxes = environment_boxes(support, True, room)
    for b in room.furniture:
        fp = _footprint(b)
        assert not _rect_overlap(fp, room.table), "furniture under the table top"
        assert np.all(fp[:2] >= room.room[:2]) and np.all(fp[2:] <= room.room[2:])
        assert b.T_world[2, 3] - b.half[2] >= room.floor_z - 1e-9  # on the floor or above
    legs = [b for b in boxes if b.role == "support" and b.half[2] > 0.03]
    assert len(legs) == 4
    walls = [b for b in boxes if b.role == "wall"]
    near = min(min(abs(w.T_world[0, 3] - c) for c in (x0, x1)) if w.half[0] < 0.02 else
               min(abs(w.T_world[1, 3] - c) for c in (y0, y1)) for w in walls)
    assert 0.25 < near < 1.6  # one wall close behind the table


def test_without_furniture_the_room_is_the_earlier_one():
    support = Support()
    old = environment_boxes(support, True, draw_room(support, np.random.default_rng(1), False))
    assert {b.role for b in old} == {"support", "floor", "wall"} and len(old) == 6
    dr = environment_boxes(support, False, draw_room(support, np.random.default_rng(1), False))
    assert [b.role for b in dr] == ["support"] and np.allclose(dr[0].half, (0.45, 0.375, 0.02))


def test_clutter_meshes_are_closed_convex_pieces():
    from datagen.scene.physics import convex_pieces

    models = clutter_models()
    assert len(models) == len(list((meshes_dir() / "clutter").glob("*.obj")))
    for m in models:  # physics takes their components' hulls: no V-HACD, no cavities
        assert m.mesh.is_watertight, m.name
        assert convex_pieces(m.mesh) is not None, m.name


def test_clutter_falls_first_and_never_inside_an_object():
    """Physics drops clutter first, objects onto it; an independent check (trimesh signed
    distance (open3d) of object surface samples to each clutter piece) finds no point
    more than the physics tolerance inside."""
    import open3d as o3d

    tools = list(load_named(specs_dir(), ["mallet", "spatula", "screwdriver"]).values())
    byname = {m.name: m for m in clutter_models()}
    clutter = [byname[f"clutter_{n}"] for n in ("book", "keyboard", "carton", "cable", "cup")]
    support = Support()
    room = draw_room(support, np.random.default_rng(4), True)
    drop = Physics(support).drop(tools, np.random.default_rng(2), clutter=clutter,
                                 table=room.table)
    assert drop.kept and len(drop.clutter) == len(drop.kept)
    rng = np.random.default_rng(0)
    for m, T in zip(tools, drop.poses, strict=True):
        pts, _ = trimesh.sample.sample_surface(m.mesh, 400, seed=int(rng.integers(1 << 30)))
        world = pts @ T[:3, :3].T + T[:3, 3]
        for k, Tc in zip(drop.kept, drop.clutter, strict=True):
            local = (world - Tc[:3, 3]) @ Tc[:3, :3]
            for piece in clutter[k].mesh.split(only_watertight=False):
                sc = o3d.t.geometry.RaycastingScene()
                sc.add_triangles(o3d.core.Tensor(piece.vertices.astype(np.float32)),
                                 o3d.core.Tensor(piece.faces.astype(np.uint32)))
                depth = -sc.compute_signed_distance(o3d.core.Tensor(
                    local.astype(np.float32))).numpy()
                assert depth.max() < 0.005, (m.name, clutter[k].name, depth.max())
    for Tc in drop.clutter:  # on the table top, not below it
        assert Tc[2, 3] > -0.01


@pytest.fixture(scope="module")
def cluttered(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("clutter") / "ds"
    run_render(RenderConfig(**SMALL, preset="mix"), out, seed=5)
    return out


def test_clutter_is_recorded_and_never_annotated(cluttered):
    man = json.loads((cluttered / "dataset.json").read_text())
    scenes = man["scenes"]["scenes"]
    assert all(s["clutter"] for s in scenes)
    assert all(n.startswith("clutter_") for s in scenes for n in s["clutter"])
    default = {f"clutter_{n}" for n in RenderConfig().clutter_kinds}
    assert {n for s in scenes for n in s["clutter"]} <= default
    assert "clutter_carton" not in default  # a YCB-Video box look-alike: only on request
    assert man["scenes"]["clutter_per_scene"]["n"] == len(scenes)
    coco = json.loads((cluttered / "coco" / "objects.json").read_text())
    names = {c["name"] for c in coco["categories"]}
    assert not any("clutter" in n or "distractor" in n for n in names)
    objects = {s["scene_id"]: s["objects"] for s in scenes}
    per_image: dict[int, int] = {}
    for a in coco["annotations"]:
        per_image[a["image_id"]] = per_image.get(a["image_id"], 0) + 1
    assert max(per_image.values()) <= max(len(o) for o in objects.values())
    for sid in objects:  # BOP: one ground-truth entry per labelled object, none for clutter
        gt = json.loads((cluttered / "train_pbr" / f"{sid:06d}" / "scene_gt.json").read_text())
        assert all(len(v) == len(objects[sid]) for v in gt.values())


def test_object_share_follows_the_knob(tmp_path):
    shares = {}
    for want in (0.08, 0.3):
        cfg = RenderConfig(**{**SMALL, "scenes": 2, "views": 3}, preset="pr",
                           object_share=(want, want), camera={"distance": (0.3, 3.0)})
        man = run_render(cfg, tmp_path / str(want), seed=1)
        shares[want] = man["scenes"]["object_share"]["mean"]
        assert abs(shares[want] - want) < 0.5 * want, shares
    assert shares[0.3] > 2 * shares[0.08]


def test_pair_twins_and_any_worker_count_give_the_same_files(tmp_path):
    """(Kill + --resume of the default config, clutter and furniture included, is
    test_contract's.)"""
    cfg = RenderConfig(**{**SMALL, "scenes": 3, "views": 1}, preset="pair")
    run_render(cfg, tmp_path / "w1", seed=2, workers=1)
    run_render(cfg, tmp_path / "w2", seed=2, workers=2)
    assert tree_digest(tmp_path / "w1") == tree_digest(tmp_path / "w2")


def test_a_textured_atlas_mesh_is_split_without_copying_its_texture(monkeypatch):
    """A baked model (bake-textures: an xatlas atlas, so thousands of UV charts, each a
    connected component, the mug's 2420, and a 2048² texture) took 12-24 GB in a render
    worker: trimesh copied the material and its image into every piece of the physics'
    split. The geometry alone is split."""
    import PIL.Image
    import trimesh

    from datagen.scene.physics import convex_pieces

    boxes = [trimesh.creation.box((0.01, 0.01, 0.01)) for _ in range(40)]
    for k, b in enumerate(boxes):
        b.apply_translation((0.02 * k, 0, 0))
    mesh = trimesh.util.concatenate(boxes)
    uv = np.random.default_rng(0).random((len(mesh.vertices), 2))
    image = PIL.Image.fromarray(np.zeros((64, 64, 3), np.uint8))
    mesh.visual = trimesh.visual.TextureVisuals(uv=uv, image=image)
    copies = []
    real_copy = trimesh.visual.material.SimpleMaterial.copy
    monkeypatch.setattr(trimesh.visual.material.SimpleMaterial, "copy",
                        lambda self: copies.append(1) or real_copy(self))
    pieces = convex_pieces(mesh)
    assert pieces is not None and len(pieces) == 40
    assert not copies, f"the material was copied {len(copies)} times"
