"""The YCB-Video part specs on the real YCB-Video models (../shared/data/ycbv_real/models,
the scanned meshes with their inner walls and handles): each named region of the model's own
points (points.xyz, YCB-Video model frame) lands on the right affordance, and a spec gives
the same parts on the pybullet YCB mesh (moved into the YCB-Video frame by the spec's
T_obj_mesh) as on the YCB-Video model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from datagen.specs.load import load_object

REPO = Path(__file__).resolve().parent.parent


def labels_of_points(model, pts: np.ndarray) -> np.ndarray:  # noqa: ANN001
    """The affordance name of the face nearest to each point."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(model.mesh.vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(model.mesh.faces, np.uint32)))
    prim = scene.compute_closest_points(o3d.core.Tensor(pts.astype(np.float32)))[
        "primitive_ids"].numpy()
    names = np.array([p.spec.affordance for p in model.parts])
    return names[model.face_part[prim]]


def _polar(p: np.ndarray, axis_xy: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    rel = p[:, :2] - axis_xy
    return np.linalg.norm(rel, axis=1), np.degrees(np.arctan2(rel[:, 1], rel[:, 0]))


def _mug(p: np.ndarray) -> list:
    # the scanned wall is 1.2 mm thick (inner surface at r = 39.7 mm, outer at 40.9 mm for
    # 0 < z < 30 mm); points.xyz samples both
    r, az = _polar(p, (-3.7, 0.7))
    return [("handle", (r > 55) & (np.abs(az) < 45), "grasp"),
            ("outer wall away from the handle", (r > 40.4) & (r < 44) & (np.abs(az) > 90) &
             (p[:, 2] > 0) & (p[:, 2] < 30), "wrap-grasp"),
            ("inner wall away from the handle", (r > 36) & (r < 40.1) & (np.abs(az) > 90) &
             (p[:, 2] > 0) & (p[:, 2] < 30), "contain")]


def _pitcher(p: np.ndarray) -> list:
    r, az = _polar(p, (-13.3, -13.4))
    return [("handle", (r > 72) & (az > 15) & (az < 75), "grasp"),
            ("outer wall opposite the handle", (r > 54) & (r < 62) & (np.abs(az + 135) < 40) &
             (p[:, 2] < 0), "wrap-grasp"),
            ("spout (-135 deg, top): not the handle", (r > 66) & (np.abs(az + 135) < 30) &
             (p[:, 2] > 60), "wrap-grasp")]


def _bowl(p: np.ndarray) -> list:
    # the scanned bottom is 1 mm thick: the outside at z = -24.4..-23.6 mm, the inner floor
    # at -23.5..-22.5 mm
    r, _ = _polar(p, (0.1, -1.0))
    return [("outer bottom", p[:, 2] < -23.8, "wrap-grasp"),
            ("inner floor (above the foot ring)", (p[:, 2] > -22.8) & (p[:, 2] < -20) & (r < 30),
             "contain")]


#: spec -> regions of points.xyz (YCB-Video frame, mm): (what, points, expected affordance)
REGIONS = {
    "035_power_drill": lambda p: [
        ("chuck (x < -70, y > 25)", (p[:, 0] < -70) & (p[:, 1] > 25), "screw"),
        ("grip (-70 < y < 0, 10 < x < 50)", (p[:, 1] > -70) & (p[:, 1] < 0) & (p[:, 0] > 10) &
         (p[:, 0] < 50), "grasp"),
        ("battery (y < -90)", p[:, 1] < -90, "support"),
        ("housing (y > 30, -40 < x < 70)", (p[:, 1] > 30) & (p[:, 0] > -40) & (p[:, 0] < 70),
         "support")],
    "037_scissors": lambda p: [("blades (y > 40)", p[:, 1] > 40, "cut"),
                               ("finger loops (y < -20)", p[:, 1] < -20, "grasp")],
    "051_large_clamp": lambda p: [("jaw loop (y < -40)", p[:, 1] < -40, "clamp"),
                                  ("spread handles (y > 30)", p[:, 1] > 30, "wrap-grasp")],
    "052_extra_large_clamp": lambda p: [("jaw loop (x < -40)", p[:, 0] < -40, "clamp"),
                                        ("spread handles (x > 30)", p[:, 0] > 30,
                                         "wrap-grasp")],
    "025_mug": _mug,
    "019_pitcher_base": _pitcher,
    "024_bowl": _bowl,
}


@pytest.mark.parametrize("name", sorted(REGIONS))
def test_named_regions_land_on_the_right_affordance(name, ycbv_models):
    models = ycbv_models
    model = load_object(REPO / "part_specs" / f"{name}.yaml", [models])
    assert model.mesh_path.resolve().is_relative_to(models.resolve())  # (a link or not)
    pts = np.loadtxt(models / name / "points.xyz")
    got = labels_of_points(model, pts)
    for what, sel, affordance in REGIONS[name](pts * 1000.0):
        assert sel.sum() >= 20, (what, int(sel.sum()))
        frac = float((got[sel] == affordance).mean())
        assert frac >= 0.9, f"{name} {what}: {frac:.2f} of {int(sel.sum())} points on " \
                            f"{affordance}"


@pytest.mark.parametrize("name", ["035_power_drill", "037_scissors", "006_mustard_bottle"])
def test_the_pybullet_mesh_gives_the_same_parts_in_the_ycbv_frame(name, shared_data,
                                                                   ycbv_models):
    pts = np.loadtxt(ycbv_models / name / "points.xyz")
    on_ycbv = load_object(REPO / "part_specs" / f"{name}.yaml", [ycbv_models])
    on_pybullet = load_object(REPO / "part_specs" / f"{name}.yaml",
                              [shared_data / "ycb_meshes"])
    assert "reoriented" in on_pybullet.mesh_path.name
    # the moved pybullet mesh lies on the YCB-Video points (its frame is the YCB-Video one)
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(on_pybullet.mesh.vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(on_pybullet.mesh.faces, np.uint32)))
    dist = scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()
    assert np.median(dist) < 0.001
    agree = (labels_of_points(on_ycbv, pts) == labels_of_points(on_pybullet, pts)).mean()
    assert agree >= 0.97, agree


def _write(mesh, root: Path, name: str) -> Path:  # noqa: ANN001
    (root / name).mkdir(parents=True)
    mesh.export(str(root / name / "textured_simple.obj"))
    return root


def test_container_specs_split_inner_walls_from_outer_walls(tmp_path):
    """On a mug and a bowl with inner walls (as scanned YCB-Video models have), placed like
    the YCB-Video models: the inside faces the opening (contain), the outside does not, the
    handle is beyond the body. (A synthetic check beside the real models' regions above:
    it runs without ../shared.)"""
    import trimesh

    cx, cy, z0, z1 = -0.0037, 0.0007, -0.039, 0.042
    walls = trimesh.creation.annulus(r_min=0.036, r_max=0.040, height=z1 - z0 - 0.005,
                                     sections=64)
    walls.apply_translation([cx, cy, (z0 + 0.005 + z1) / 2])
    bottom = trimesh.creation.cylinder(radius=0.040, height=0.005, sections=64)
    bottom.apply_translation([cx, cy, z0 + 0.0025])
    handle = trimesh.creation.box([0.020, 0.010, 0.050])
    handle.apply_translation([cx + 0.058, cy, 0.0])
    mug = trimesh.util.concatenate([walls, bottom, handle])
    # bounds like the real mug's (x -50..66 mm): the centered selectors then fit
    rim = trimesh.creation.box([0.001, 0.001, 0.001])
    rim.apply_translation([-0.0495, 0.0, 0.0])
    mug = trimesh.util.concatenate([mug, rim])
    m = load_object(REPO / "part_specs" / "025_mug.yaml", [_write(mug, tmp_path, "025_mug")])
    aff = np.array([p.spec.affordance for p in m.parts])[m.face_part]
    c, n = m.mesh.triangles_center, m.mesh.face_normals
    r = np.linalg.norm(c[:, :2] - [cx, cy], axis=1)
    inner = (np.abs(r - 0.036) < 0.001) & ((n[:, :2] * (c[:, :2] - [cx, cy])).sum(1) < 0)
    outer = (np.abs(r - 0.040) < 0.001) & ((n[:, :2] * (c[:, :2] - [cx, cy])).sum(1) > 0) & \
        (np.abs(n[:, 2]) < 0.1)
    inner_bottom = (np.abs(c[:, 2] - (z0 + 0.005)) < 1e-4) & (n[:, 2] > 0.9) & (r < 0.035)
    outer_bottom = (np.abs(c[:, 2] - z0) < 1e-4) & (n[:, 2] < -0.9)
    handle_faces = c[:, 0] > cx + 0.049
    for what, sel, expected in (("inner wall", inner, "contain"),
                                ("inner bottom", inner_bottom, "contain"),
                                ("outer wall", outer, "wrap-grasp"),
                                ("outer bottom", outer_bottom, "wrap-grasp"),
                                ("handle", handle_faces, "grasp")):
        assert sel.sum() > 4, what
        assert (aff[sel] == expected).all(), (what, np.unique(aff[sel], return_counts=True))

    # a bowl: a spherical shell cut at the rim, inside and outside surfaces
    outer_s = trimesh.creation.icosphere(subdivisions=4, radius=0.080)
    inner_s = trimesh.creation.icosphere(subdivisions=4, radius=0.076)
    inner_s.invert()
    shell = trimesh.util.concatenate([outer_s, inner_s])
    keep = shell.triangles_center[:, 2] < 0.0
    bowl = shell.submesh([np.nonzero(keep)[0]], append=True)
    bowl.apply_translation([0.0001, -0.0008, 0.030])  # rim at z = 30 mm, as the real bowl
    b = load_object(REPO / "part_specs" / "024_bowl.yaml", [_write(bowl, tmp_path, "024_bowl")])
    aff = np.array([p.spec.affordance for p in b.parts])[b.face_part]
    r = np.linalg.norm(b.mesh.triangles_center - [0.0001, -0.0008, 0.030], axis=1)
    # the bounds centre of this hemisphere shell sits lower than the real bowl's: the spec's
    # opening point (27 mm above it) is still inside the rim; all faces but the rim's few
    assert (aff[r < 0.0775] == "contain").mean() > 0.97
    assert (aff[r > 0.0785] == "wrap-grasp").mean() > 0.97
