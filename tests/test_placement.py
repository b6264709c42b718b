"""render's placement: objects stand on their natural base (the spec's up axis, else the
tallest likely stable pose), a share lies or leans, physics settles them; the resting state
is recorded; the placement draws from its own stream."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from helpers import tree_digest

from datagen.jobs.render import run_render
from datagen.jobs.validate import validate
from datagen.scene.config import RenderConfig
from datagen.scene.physics import Physics, Support
from datagen.scene.placement import place, rest_poses, resting_state
from datagen.specs.load import load_object

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
SMALL = dict(scenes=2, views=2, width=160, height=120, objects_per_scene=(3, 4))


def _model(tmp_path: Path, name: str, mesh: trimesh.Trimesh, up: str | None = None):
    """A one-part spec of `mesh` (written as OBJ), naming `up` or not."""
    path = tmp_path / f"{name}.obj"
    mesh.export(path)
    text = (f"name: {name}\nid: 7\nmesh: {path}\nphysics: {{mass: 0.3}}\n"
            + (f'upright: {{up: "{up}"}}\n' if up else "")
            + "parts:\n  - {name: all, id: 1, affordance: grasp, select: rest}\n")
    (tmp_path / f"{name}.yaml").write_text(text)
    return load_object(tmp_path / f"{name}.yaml")


def _box(extents: tuple[float, float, float]) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=extents)


def _can(axis: int) -> trimesh.Trimesh:
    """A closed can 10 cm tall, 6.8 cm across, its axis along x (0) or z (2)."""
    m = trimesh.creation.cylinder(radius=0.034, height=0.10, sections=32)
    if axis == 0:
        m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    return m


def _world_points(model, T: np.ndarray) -> np.ndarray:
    return np.asarray(model.mesh.vertices) @ T[:3, :3].T + T[:3, 3]


@pytest.fixture(scope="module")
def shapes(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("shapes")
    return {"box_y": _model(d, "box_y", _box((0.06, 0.16, 0.09)), "+y"),  # stands on -y
            "box": _model(d, "box", _box((0.14, 0.05, 0.07))),  # no up: its long axis x
            "can_x": _model(d, "can_x", _can(0), "+x"),
            "can": _model(d, "can", _can(2))}


def test_a_box_placed_upright_stands_on_its_base(shapes):
    """The spec's up axis (+y, not the mesh's z) ends up along the table normal, the -y
    face on the table; a box without one stands on an end (its tallest likely pose)."""
    ph = Physics(Support())
    for seed in range(3):
        box, plain = shapes["box_y"], shapes["box"]
        res = place(ph, [box, plain], np.random.default_rng(seed), "upright")
        T, T2 = res.poses
        assert np.degrees(np.arccos(T[:3, :3] @ [0, 1, 0] @ [0, 0, 1])) < 2.0
        pts = _world_points(box, T)
        base = np.asarray(box.mesh.vertices)[:, 1] < -0.079
        assert np.abs(pts[base, 2]).max() < 5e-4 and pts[:, 2].min() > -2e-4  # on the table
        assert abs(pts[:, 2].max() - 0.16) < 1e-3
        pts2 = _world_points(plain, T2)
        assert abs(pts2[:, 2].max() - 0.14) < 1e-3 and pts2[:, 2].min() > -2e-4
        assert [r["state"] for r in res.rest] == ["standing", "standing"]
        assert [r["placed"] for r in res.rest] == ["standing", "standing"]
        assert res.rest[0]["tilt_deg"] < 2.0
    ph.close()


def test_a_can_stands_on_its_end(shapes):
    ph = Physics(Support())
    for seed in range(3):
        cans = [shapes["can_x"], shapes["can"], shapes["can_x"]]
        res = place(ph, cans, np.random.default_rng(seed), "upright")
        for m, T in zip(cans, res.poses, strict=True):
            axis = T[:3, :3] @ ([1, 0, 0] if m.name == "can_x" else [0, 0, 1])
            assert abs(axis[2]) > np.cos(np.radians(2))  # on an end, not on its side
            z = _world_points(m, T)[:, 2]
            assert abs(z.max() - 0.10) < 1e-3 and -2e-4 < z.min() < 5e-4
            if m.name == "can_x":  # up named: on its -x end
                assert axis[2] > 0
    ph.close()


def test_mixed_lays_some_down_and_every_placement_settles(shapes):
    ph = Physics(Support())
    rest = []
    for seed in range(10):
        ms = [shapes[k] for k in ("box_y", "box", "can_x", "can", "box_y")]
        res = place(ph, ms, np.random.default_rng(seed), "mixed")
        assert res.rest_motion_m < 1e-3
        rest += res.rest
    states = [r["state"] for r in rest]
    share = states.count("standing") / len(states)
    assert 0.6 <= share <= 0.95, states
    assert "lying" in states and {r["placed"] for r in rest} >= {"standing", "lying"}
    for r in rest:  # what it was set as is what it rests as, but for what physics moved
        if r["placed"] == "standing":
            assert r["state"] == "standing", r
    ph.close()


def test_resting_state_names_the_pose(shapes):
    rp = rest_poses(shapes["box_y"])
    R_up = rp.R[rp.upright]
    assert resting_state(rp, R_up)["state"] == "standing"
    k = int(np.argmax(rp.p))  # the most probable: lying on a large face
    lying = resting_state(rp, rp.R[k])
    assert lying["state"] == "lying" and lying["stable_pose"] == k
    assert lying["tilt_deg"] > 80
    from scipy.spatial.transform import Rotation

    leaning = Rotation.from_euler("x", 35, degrees=True).as_matrix() @ R_up
    got = resting_state(rp, leaning)
    assert got["state"] == "leaning" and 34 < got["tilt_deg"] < 36
    # without a spec's up either end counts: upside down still stands
    plain = rest_poses(shapes["box"])
    flip = Rotation.from_euler("x", 180, degrees=True).as_matrix() @ plain.R[plain.upright]
    assert resting_state(plain, flip)["state"] == "standing"
    flip_y = Rotation.from_euler("x", 180, degrees=True).as_matrix() @ R_up
    assert resting_state(rp, flip_y)["state"] != "standing"


def test_placement_draws_from_its_own_stream(tmp_path):
    """Placing instead of dropping changes where the objects are, nothing else drawn: the
    objects, the cameras' yaw, pitch, distance and roll, the lights, the surfaces; DR
    scenes keep the drop (and files) of earlier versions."""
    base = dict(SMALL, views=1, preset="pr", furniture=False, object_share=None,
                clutter_per_scene=(0, 0))
    views = {}
    for mode in ("drop", "mixed"):
        man = run_render(RenderConfig(**base, placement=mode), tmp_path / mode, seed=5)
        assert {s["placement"] for s in man["scenes"]["scenes"]} == {mode}
        views[mode] = [json.loads(p.read_text()) for p in sorted(
            (tmp_path / mode / ".done").glob("0*.json"))]
    a, b = views["drop"], views["mixed"]
    assert [s["objects"] for s in a] == [s["objects"] for s in b]
    for sa, sb in zip(a, b, strict=True):
        assert sa["T_world_objs"] != sb["T_world_objs"]
        for va, vb in zip(sa["views"], sb["views"], strict=True):
            assert va["camera"] | {"object_share": 0} == vb["camera"] | {"object_share": 0}
            assert (va["surfaces"], va["lights"]) == (vb["surfaces"], vb["lights"])
    mix = {}
    for mode in ("auto", "drop"):
        run_render(RenderConfig(**dict(SMALL, views=1, preset="mix"), placement=mode),
                   tmp_path / f"mix-{mode}", seed=5)
        mix[mode] = {k: v for k, v in tree_digest(tmp_path / f"mix-{mode}").items()
                     if "/000001/" in k}  # scene 1: DR
    assert mix["auto"] and mix["auto"] == mix["drop"]


def test_resting_states_are_in_the_manifest_and_validate_passes(tmp_path):
    out = tmp_path / "pr"
    man = run_render(RenderConfig(**SMALL, preset="pr"), out, seed=2)
    for s in man["scenes"]["scenes"]:
        assert s["placement"] == "mixed" and len(s["rest"]) == len(s["objects"])
        for r in s["rest"]:
            assert r["state"] in ("standing", "lying", "leaning")
            assert r["placed"] in ("standing", "lying", "leaning", "drop")
            assert 0 <= r["tilt_deg"] <= 180 and r["stable_pose"] >= 0
    res = man["scenes"]["resting"]["mixed"]
    assert res["n"] == sum(len(s["objects"]) for s in man["scenes"]["scenes"])
    assert abs(res["standing"] + res["lying"] + res["leaning"] - 1) < 1e-3
    assert validate(out).summary() == []


@pytest.mark.skipif(not (SHARED / "ycb_meshes").is_dir(), reason=f"needs {SHARED}/ycb_meshes")
def test_ycb_video_cans_and_boxes_stand_when_placed_upright(tmp_path):
    """The shipped YCB-Video specs name their up axis: on the pybullet YCB meshes (moved
    into the YCB-Video frame), cans stand on their bottoms and boxes on their ends."""
    cfg = RenderConfig(**{**SMALL, "scenes": 1, "views": 1, "objects_per_scene": (4, 4)},
                       preset="pr",
                       placement="upright", models=[str(SHARED / "ycb_meshes")],
                       objects=["002_master_chef_can", "003_cracker_box",
                                "005_tomato_soup_can", "006_mustard_bottle"])
    man = run_render(cfg, tmp_path / "ycb", seed=1)
    rest = [r for s in man["scenes"]["scenes"] for r in s["rest"]]
    assert len(rest) == 4 and all(r["state"] == "standing" and r["tilt_deg"] < 5
                                  for r in rest), rest
