from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from datagen.errors import InputError
from datagen.specs.affordances import affordance_names, map_to_set
from datagen.specs.load import find_specs, load_named, load_object
from datagen.specs.schema import read_spec
from datagen.specs.split import part_center_of_mass

TOOLS = ["mallet", "spatula", "wooden_spoon", "screwdriver", "garden_shovel"]


def test_every_shipped_spec_is_valid(repo):
    paths = find_specs(repo / "part_specs")
    specs = [read_spec(p) for p in paths]
    assert len(specs) == 26
    assert len({s.id for s in specs}) == len(specs)
    ycb = [s for s in specs if s.name[:3].isdigit()]
    assert len(ycb) == 21 and sum(len(s.parts) for s in ycb) == 31  # the YCB-Video split


@pytest.mark.parametrize("name", TOOLS)
def test_tool_split_is_complete_and_frames_sensible(repo, name):
    m = load_object(repo / "part_specs" / f"{name}.yaml")
    assert sorted(np.concatenate([p.face_ids for p in m.parts])) == list(range(len(m.mesh.faces)))
    for p in m.parts:
        assert p.com_method == "volume"  # procedural parts are closed surfaces
        lo, hi = p.mesh.bounds
        assert np.all(p.T_obj_part[:3, 3] >= lo - 1e-9) and np.all(p.T_obj_part[:3, 3] <= hi + 1e-9)
        np.testing.assert_allclose(p.T_obj_part[:3, :3], np.eye(3))
    grasp = [p for p in m.parts if p.spec.affordance == "grasp"]
    assert len(grasp) == 1 and grasp[0].T_obj_part[0, 3] < 0  # handle at low x


def _write(tmp: Path, body: str, mesh: trimesh.Trimesh | None = None) -> Path:
    (mesh or trimesh.creation.box(extents=(0.2, 0.1, 0.05)).subdivide_to_size(0.01)).export(
        tmp / "m.obj")
    p = tmp / "s.yaml"
    p.write_text(body)
    return p


BASE = "name: thing\nid: 7\nmesh: m.obj\nparts:\n"


@pytest.mark.parametrize("parts, words", [
    ("  - {name: a, id: 1, affordance: hammer, select: rest}\n", "unknown affordance"),
    ("  - {name: a, id: 1, affordance: grasp, select: {halfspace: {axis: x, below: 0.6}}}\n"
     "  - {name: b, id: 2, affordance: cut, select: {halfspace: {axis: x, above: 0.4}}}\n",
     "both select"),
    ("  - {name: a, id: 1, affordance: grasp, select: {halfspace: {axis: x, below: 0.5}}}\n",
     "in no part"),
    ("  - {name: a, id: 1, affordance: grasp, select: {halfspace: {axis: x, below: -1}}}\n"
     "  - {name: b, id: 2, affordance: cut, select: rest}\n", "selects no faces"),
    ("  - {name: a, id: 1, affordance: grasp, select: rest}\n"
     "  - {name: a, id: 2, affordance: cut, select: rest}\n", "duplicate part name"),
    ("  - {name: a, id: 1, affordance: grasp, select: {}}\n", "exactly one of"),
    ("  - {name: a, id: 0, affordance: grasp, select: rest}\n", "parts.0.id"),
])
def test_bad_specs_name_file_and_problem(tmp_path, parts, words):
    p = _write(tmp_path, BASE + parts)
    with pytest.raises(InputError) as e:
        load_object(p)
    assert words in e.value.line() and str(p) in e.value.line()


@pytest.mark.parametrize("head, words", [
    ("id: true", "valid integer"),  # had become 1
    ("id: '101'", "valid integer"),
    ("id: 99999999999999999999", "less than or equal to 999999"),
    ("id: 7\nsymmetry: {type: discrete, transforms: [[2, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, "
     "0, 0, 0, 1]]}", "symmetry transform"),
])
def test_a_spec_id_is_an_integer_and_a_symmetry_rigid(tmp_path, head, words):
    p = _write(tmp_path, BASE.replace("id: 7", head) + "  - {name: a, id: 1, affordance: "
               "grasp, select: rest}\n")
    with pytest.raises(InputError) as e:
        load_object(p)
    assert words in e.value.line(), e.value.line()


def test_broken_yaml_and_missing_mesh(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("name: [unclosed\n")
    with pytest.raises(InputError, match="broken YAML at line"):
        read_spec(p)
    p.write_text(BASE.replace("m.obj", "nope.obj") + "  - {name: a, id: 1, affordance: grasp, "
                 "select: rest}\n")
    with pytest.raises(InputError, match="mesh not found"):
        load_object(p)


def test_normalized_selectors_ignore_translation(tmp_path):
    """YCB-Video vs BOP ycbv frames differ by a translation (and mm): same split."""
    mesh = trimesh.load(Path(__file__).parent.parent / "meshes/tools/mallet.obj", process=False)
    body = BASE + ("  - {name: a, id: 1, affordance: grasp, select: {halfspace: {axis: x, "
                   "below: 0.7}}}\n  - {name: b, id: 2, affordance: pound, select: rest}\n")
    a = load_object(_write(tmp_path, body, mesh))
    shifted = mesh.copy()
    shifted.apply_translation([0.013, -0.2, 0.05])
    shifted.apply_scale(1000.0)  # BOP models are in mm
    shifted.export(tmp_path / "bop.obj")
    b = load_object(tmp_path / "s.yaml", mesh_override=tmp_path / "bop.obj", scale_override=0.001)
    for pa, pb in zip(a.parts, b.parts, strict=True):
        np.testing.assert_array_equal(pa.face_ids, pb.face_ids)
        np.testing.assert_allclose(pb.T_obj_part[:3, 3] - pa.T_obj_part[:3, 3],
                                   [0.013, -0.2, 0.05], atol=1e-6)


def test_center_of_mass_methods():
    box = trimesh.creation.box(extents=(0.2, 0.1, 0.1))
    com, method = part_center_of_mass(box)
    assert method == "volume" and np.allclose(com, 0)
    # a planar cut leaves one boundary loop: filled, it is a solid again
    cyl = trimesh.creation.cylinder(radius=0.05, height=0.2, sections=32)
    cut = cyl.submesh([np.nonzero(cyl.triangles_center[:, 2] > -0.099)[0]], append=True)
    com, method = part_center_of_mass(cut)
    assert method == "volume-filled" and np.allclose(com, 0, atol=1e-6)
    # a boundary that is not a set of simple loops (two triangles touching at one vertex):
    # area-weighted surface centroid
    bowtie = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]],
                             [[0, 1, 2], [0, 3, 4]], process=False)
    com, method = part_center_of_mass(bowtie)
    assert method == "surface" and np.allclose(com, 0)


def test_surface_fallback_on_real_scan(shared_data, repo):
    m = load_object(repo / "part_specs/037_scissors.yaml", [shared_data / "ycb_meshes"])
    assert not m.mesh.is_watertight
    assert {p.com_method for p in m.parts} <= {"surface", "volume-filled"}
    handles, blades = m.parts
    assert handles.T_obj_part[0, 3] < blades.T_obj_part[0, 3]


def test_hull_depth_separates_container_inside(tmp_path):
    """A procedural mug: inside wall and floor are deep inside the hull, outside is on it."""
    wall = trimesh.creation.annulus(r_min=0.035, r_max=0.04, height=0.09, sections=48)
    floor = trimesh.creation.cylinder(radius=0.035, height=0.006, sections=48)
    floor.apply_translation([0, 0, -0.042])
    handle = trimesh.creation.torus(major_radius=0.025, minor_radius=0.006)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([0.0715, 0, 0])  # just clear of the wall
    mug = trimesh.util.concatenate([wall, floor, handle]).subdivide_to_size(0.006)
    p = _write(tmp_path, BASE + (
        "  - {name: handle, id: 1, affordance: grasp, select: {box: {min: [0.563, null, null]}}}\n"
        "  - {name: inside, id: 2, affordance: contain, select: {box: {max: [0.5629, null, null]},"
        " hull_depth: {min: 0.003}}}\n"
        "  - {name: body, id: 3, affordance: wrap-grasp, select: rest}\n"), mug)
    m = load_object(p)
    inside = m.parts[1].mesh.triangles_center
    radial = np.linalg.norm(inside[:, :2], axis=1)
    assert len(inside) > 100 and radial.max() <= 0.0351  # inner wall and floor only
    body = m.parts[2].mesh.triangles_center
    on_outside = (np.linalg.norm(body[:, :2], axis=1) > 0.0399) | (np.abs(body[:, 2]) > 0.042)
    assert on_outside.all()


def test_vocabulary_and_mappings():
    assert affordance_names() == {1: "grasp", 2: "screw", 3: "scoop", 4: "pound", 5: "support",
                                  6: "cut", 7: "wrap-grasp", 8: "contain", 9: "clamp"}
    umd = map_to_set("umd")
    assert umd[1] == 1 and umd[6] == 2 and umd[2] == 0  # grasp, cut; screw has none
    iit = map_to_set("iit-aff")
    assert iit[8] == 1 and iit[7] == 9


def test_part_mesh_selector(tmp_path):
    """A separate part mesh picks the object faces on its surface."""
    mesh = trimesh.load(Path(__file__).parent.parent / "meshes/tools/mallet.obj", process=False)
    head = trimesh.creation.cylinder(radius=0.032, height=0.12, sections=40)
    head.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    head.apply_translation([0.1571 - 0.032, 0, 0])
    head.export(tmp_path / "head.obj")
    # tolerance under the 0.2 mm gap between head and handle end cap
    p = _write(tmp_path, BASE + "  - {name: head, id: 1, affordance: pound, select: "
               "{mesh: head.obj, mesh_tolerance: 0.0001}}\n"
               "  - {name: handle, id: 2, affordance: grasp, select: rest}\n", mesh)
    m = load_object(p)
    ref = load_object(Path(__file__).parent.parent / "part_specs/mallet.yaml")
    np.testing.assert_array_equal(m.parts[0].face_ids, ref.parts[1].face_ids)


def test_specs_export_writes_each_part_as_ply_in_the_object_frame(tmp_path, repo):
    import json

    import trimesh
    from typer.testing import CliRunner

    from datagen.cli import app

    res = CliRunner().invoke(app, ["specs", "export", str(repo / "part_specs/mallet.yaml"),
                                   str(repo / "part_specs/screwdriver.yaml"),
                                   "--out", str(tmp_path / "exp")])
    assert res.exit_code == 0, res.output
    for name in ("mallet", "screwdriver"):
        info = json.loads((tmp_path / "exp" / name / "parts.json").read_text())
        model = load_object(repo / "part_specs" / f"{name}.yaml")
        assert info["object"] == name and len(info["parts"]) == len(model.parts)
        faces = 0
        for entry, part in zip(info["parts"], model.parts, strict=True):
            ply = trimesh.load(tmp_path / "exp" / name / entry["file"], process=False)
            faces += len(ply.faces)
            assert entry["affordance"] == part.spec.affordance
            assert np.allclose(entry["T_obj_part"], part.T_obj_part)
            assert np.allclose(ply.bounds, part.mesh.bounds, atol=1e-6)  # object frame, m
        assert faces == len(model.mesh.faces)
    again = CliRunner().invoke(app, ["specs", "export", str(repo / "part_specs/mallet.yaml"),
                                     "--out", str(tmp_path / "exp")])
    assert again.exit_code == 2 and "not empty" in again.output


def _symmetry_misfit(m) -> float:  # noqa: ANN001 - ObjectModel
    """The largest distance (as a share of the diameter) from the object's surface, moved
    by each declared symmetry, back to the surface (95th percentile: a scan has its dents;
    object frame, offset in mm)."""
    from scipy.spatial import cKDTree
    from scipy.spatial.transform import Rotation

    sym = m.spec.symmetry
    surf = np.asarray(m.mesh.sample(40000, seed=0) if hasattr(m.mesh, "sample") else [])
    pts = surf[::8]
    moves = []
    for t in sym.transforms:
        T = np.reshape(np.asarray(t, float), (4, 4))
        T[:3, 3] /= 1000
        moves.append(T)
    if sym.type == "continuous":
        c = np.asarray(sym.offset) / 1000
        for a in (30, 90, 145, 200):
            T = np.eye(4)
            T[:3, :3] = Rotation.from_rotvec(np.radians(a) * np.asarray(sym.axis)).as_matrix()
            T[:3, 3] = c - T[:3, :3] @ c
            moves.append(T)
    tree = cKDTree(surf)
    diam = float(np.linalg.norm(np.ptp(surf, axis=0)))
    return max(np.percentile(tree.query(pts @ T[:3, :3].T + T[:3, 3])[0], 95)
               for T in moves) / diam


def test_declared_symmetries_hold_on_the_meshes(repo, request):
    """Every symmetry a spec declares maps the mesh onto itself within 2 % of its diameter
    (the shipped tools here; the YCB-Video objects with their real models when present)."""
    ycbv = repo.parent / "shared" / "data" / "ycbv_real" / "models"  # the real meshes
    checked = []
    for p in find_specs(repo / "part_specs"):
        spec = read_spec(p)
        if spec.symmetry.type == "none":
            continue
        try:
            m = load_object(p, [ycbv], textures=False)
        except InputError:  # a YCB-Video model that is not here
            continue
        if spec.name[:3].isdigit() and not (ycbv / spec.name).is_dir():
            continue  # a pybullet stand-in, not the model the symmetry is declared for
        assert _symmetry_misfit(m) < 0.02, spec.name
        checked.append(spec.name)
    assert {"mallet", "spatula", "wooden_spoon", "screwdriver"} <= set(checked)


def test_a_label_only_model_is_split_once_and_read_back_from_the_cache(tmp_path,
                                                                        monkeypatch):
    """load_object(textures=False) keeps each split model in the cache by the bytes of its
    spec and mesh: the second load returns the same arrays; a changed mesh is split anew."""
    import shutil

    from datagen.specs import load as L

    monkeypatch.setenv("DATAGEN_CACHE", str(tmp_path / "cache"))
    repo = Path(__file__).resolve().parents[1]
    spec = tmp_path / "mallet.yaml"
    text = (repo / "part_specs/mallet.yaml").read_text()
    mesh_rel = next(ln.split(":", 1)[1].strip() for ln in text.splitlines()
                    if ln.startswith("mesh:"))
    src = L.resolve_mesh(L.read_spec(repo / "part_specs/mallet.yaml"),
                         repo / "part_specs/mallet.yaml")
    shutil.copy(src, tmp_path / "m.obj")
    spec.write_text(text.replace(f"mesh: {mesh_rel}", "mesh: m.obj"))
    first = L.load_object(spec, textures=False)
    assert len(list((tmp_path / "cache" / "models").glob("*.pkl"))) == 1
    calls = []
    monkeypatch.setattr(L, "load_mesh", lambda *a, **k: calls.append(a) or None)
    again = L.load_object(spec, textures=False)
    assert not calls  # read back, not split
    assert np.array_equal(again.mesh.vertices, first.mesh.vertices)
    assert np.array_equal(again.mesh.faces, first.mesh.faces)
    assert again.digest == first.digest and again.spec_path == spec
    for a, b in zip(again.parts, first.parts, strict=True):
        assert np.array_equal(a.face_ids, b.face_ids) and np.allclose(a.T_obj_part,
                                                                      b.T_obj_part)
    monkeypatch.undo()
    monkeypatch.setenv("DATAGEN_CACHE", str(tmp_path / "cache"))
    with open(tmp_path / "m.obj", "a") as f:
        f.write("\n# changed\n")
    L.load_object(spec, textures=False)
    assert len(list((tmp_path / "cache" / "models").glob("*.pkl"))) == 2


def test_an_object_is_found_by_one_of_its_names():
    """--objects hammer is the mallet (its `names:`), "power drill" 035_power_drill (its
    spoken name); a name and its spec together, or a name no spec has, are refused."""
    from datagen.errors import InputError
    from datagen.paths import specs_dir
    from datagen.specs.load import spec_path_of

    folder = specs_dir()
    assert spec_path_of(folder, "hammer").name == "mallet.yaml"
    assert spec_path_of(folder, "Power Drill").name == "035_power_drill.yaml"
    assert spec_path_of(folder, "mallet").name == "mallet.yaml"
    with pytest.raises(InputError, match="same spec"):
        load_named(folder, ["hammer", "mallet"])
    with pytest.raises(InputError, match="no spec has it among its names"):
        spec_path_of(folder, "unicorn")
