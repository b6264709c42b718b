"""label-icp on synthetic captures with known poses (sample-dataset --layout capture): the
recovered poses, the estimated trajectory, global search, single frames of YCB-Video models,
the failure modes, and the output labelled by parts-from-poses."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from datagen.capture.propagate import keep_spin
from datagen.capture.reader import read_capture, read_tum, tum_lines
from datagen.cli import app
from datagen.errors import InputError
from datagen.jobs.sample_capture import make_capture, perturbed_init
from datagen.jobs.validate import validate
from datagen.paths import specs_dir
from datagen.specs.load import load_named

runner = CliRunner()
TOOLS = ["mallet", "spatula", "screwdriver"]


def _objects(shared: Path) -> tuple[list[str], list[Path]]:
    """Two shipped tools and a YCB-Video model when ../shared/data has them, else three
    tools."""
    ycbv = shared / "ycbv_models"
    if (ycbv / "006_mustard_bottle" / "textured_simple.obj").is_file():
        return ["mallet", "spatula", "006_mustard_bottle"], [ycbv]
    return TOOLS, []


@pytest.fixture(scope="module")
def capture(tmp_path_factory, request) -> dict:
    shared = Path(__file__).resolve().parents[1].parent / "shared" / "data"
    names, models = _objects(shared)
    root = tmp_path_factory.mktemp("capture") / "cap"
    # stereo depth: the Xtion model's noise pattern, shared by the frames as a real sensor's
    # is, pulls frame-to-frame odometry towards standing still (2-3 cm of drift over the
    # sweep, objects still within 5 mm); these tests are about label-icp's pipeline
    truth = make_capture(root, names, frames=30, seed=3, models_dirs=models, noise="stereo")
    return {"root": root, "names": names, "models": models, "truth": truth}


def _perturbed(truth: dict, seed: int) -> dict:
    return perturbed_init(truth["objects"], seed)


def _errors(out: Path, cap: dict) -> dict[str, float]:
    """ADD (mm) per object, ADD-S for the objects whose spec has a symmetry."""
    man = json.loads((out / "dataset.json").read_text())
    models = load_named(specs_dir(), cap["names"], cap["models"])
    errs = {}
    for name, o in man["objects"].items():
        m = models[name]
        pts = np.asarray(m.mesh.vertices)
        Te, Tg = np.asarray(o["T_world_obj"]), np.asarray(cap["truth"]["objects"][name])
        pe, pg = pts @ Te[:3, :3].T + Te[:3, 3], pts @ Tg[:3, :3].T + Tg[:3, 3]
        sym = m.spec.symmetry.type != "none"
        errs[name] = 1000 * float(cKDTree(pe).query(pg)[0].mean() if sym else
                                  np.linalg.norm(pe - pg, axis=1).mean())
    return errs


def _run(args: list[str]) -> str:
    res = runner.invoke(app, ["label-icp", *args])
    assert res.exit_code == 0, res.output
    return res.output


def _init(tmp_path: Path, cap: dict, seed: int) -> Path:
    p = tmp_path / "init.yaml"
    p.write_text(yaml.safe_dump(_perturbed(cap["truth"], seed)))
    return p


def _models_args(cap: dict) -> list[str]:
    return [a for m in cap["models"] for a in ("--models", str(m))]


def test_recovers_poses_from_perturbed_guesses_with_the_given_trajectory(capture, tmp_path):
    out = tmp_path / "out"
    _run([str(capture["root"]), "--objects", ",".join(capture["names"]), "--init",
          str(_init(tmp_path, capture, 1)), "--out", str(out), *_models_args(capture)])
    errs = _errors(out, capture)
    assert all(e < 5.0 for e in errs.values()), errs
    man = json.loads((out / "dataset.json").read_text())
    assert man["trajectory"]["source"] == "given"
    for o in man["objects"].values():
        assert o["coverage"] > 0.8 and o["fitness"] > 0.5 and o["rmse_mm"] < 4
        assert o["silhouette"] >= 0.4 and o["confidence"] > 0.5
    assert validate(out).summary() == []
    # the run scored by `eval poses` against the capture's truth.json: every frame, every
    # object, the same ADD(-S) as computed above from T_world_obj
    res = runner.invoke(app, ["eval", "poses", str(capture["root"]), str(out), "--out",
                              str(tmp_path / "eval.json")])
    assert res.exit_code == 0, res.output
    rows = json.loads((tmp_path / "eval.json").read_text())["poses"]["per_object"]
    assert set(rows) == set(errs)
    for name, r in rows.items():
        assert r["n"] == 30 and r["missed"] == 0
        got = r["adds_mean_mm"] if r["symmetric"] else r["add_mean_mm"]
        assert got == pytest.approx(errs[name], abs=0.5), (name, r, errs)


def test_recovers_poses_with_an_estimated_trajectory(capture, tmp_path):
    cap = tmp_path / "cap"
    shutil.copytree(capture["root"], cap, symlinks=True)
    (cap / "trajectory.txt").unlink()
    out = tmp_path / "out"
    _run([str(cap), "--objects", ",".join(capture["names"]), "--init",
          str(_init(tmp_path, capture, 2)), "--out", str(out), *_models_args(capture)])
    errs = _errors(out, capture)
    assert all(e < 5.0 for e in errs.values()), errs
    man = json.loads((out / "dataset.json").read_text())
    traj = man["trajectory"]
    assert traj["source"] == "estimated" and traj["edges"] >= 29 and traj["worst_edges"]
    every = json.loads((out / traj["edges_file"]).read_text())
    assert len(every) == traj["edges"] and sum(e["loop"] for e in every) == traj["loop_edges"]
    assert min(e["fitness"] for e in every) == traj["fitness_min"]
    est = read_tum(out / "trajectory.txt", 30)
    truth = [np.asarray(T) for T in capture["truth"]["trajectory"]]
    drift = max(np.linalg.norm(a[:3, 3] - b[:3, 3]) for a, b in zip(est, truth, strict=True))
    assert drift < 0.01, drift  # the camera path itself, within 1 cm everywhere


def test_global_search_finds_the_objects_without_a_guess(capture, tmp_path):
    out = tmp_path / "out"
    _run([str(capture["root"]), "--objects", ",".join(capture["names"]), "--global",
          "--out", str(out), *_models_args(capture)])
    errs = _errors(out, capture)
    assert sum(e < 5.0 for e in errs.values()) >= 2, errs


def test_per_frame_polish_stays_within_its_bounds_and_labels_validate(capture, tmp_path):
    out = tmp_path / "out"
    _run([str(capture["root"]), "--objects", ",".join(capture["names"]), "--init",
          str(_init(tmp_path, capture, 4)), "--per-frame", "--out", str(out),
          *_models_args(capture)])
    man = json.loads((out / "dataset.json").read_text())
    fused = {o["obj_id"]: np.asarray(o["T_world_obj"]) for o in man["objects"].values()}
    gt = json.loads((out / "train/000000/scene_gt.json").read_text())
    traj = read_tum(out / "trajectory.txt", 30)
    for im, insts in gt.items():
        for g in insts:
            T = np.eye(4)
            T[:3, :3] = np.reshape(g["cam_R_m2c"], (3, 3))
            T[:3, 3] = np.asarray(g["cam_t_m2c"]) / 1000
            T_world = traj[int(im)] @ T
            assert np.linalg.norm(T_world[:3, 3] - fused[g["obj_id"]][:3, 3]) <= 0.0101
    parts = tmp_path / "parts"
    res = runner.invoke(app, ["parts-from-poses", str(out), "--out", str(parts)])
    assert res.exit_code == 0, res.output
    assert validate(parts).summary() == []
    coco = json.loads((parts / "coco/parts.json").read_text())
    assert len(coco["images"]) == 30 and len(coco["annotations"]) > 100
    # refer reads the real frames' depth from the label-icp output the labels came from
    res = runner.invoke(app, ["refer", str(parts), "--xyz"])
    assert res.exit_code == 0, res.output
    man = json.loads((parts / "refer/manifest.json").read_text())
    assert man["xyz"] == {"written": 30, "no_depth": 0} and man["refs"] > 30
    assert validate(parts).summary() == []


def test_a_single_frame_of_ycbv_models_registers(tmp_path, shared_data):
    ycbv = shared_data / "ycbv_models"
    names = ["003_cracker_box", "035_power_drill", "006_mustard_bottle"]
    if not all((ycbv / n / "textured_simple.obj").is_file() for n in names):
        pytest.skip("../shared/data/ycbv_models is not here")
    cap = {"names": names, "models": [ycbv], "root": tmp_path / "cap"}
    cap["truth"] = make_capture(cap["root"], names, frames=1, seed=6, models_dirs=[ycbv])
    out = tmp_path / "out"
    _run([str(cap["root"]), "--objects", ",".join(names), "--init",
          str(_init(tmp_path, cap, 5)), "--out", str(out), "--models", str(ycbv)])
    errs = _errors(out, cap)
    assert all(e < 5.0 for e in errs.values()), errs
    man = json.loads((out / "dataset.json").read_text())
    assert man["capture"]["frames"] == 1


# -- failure modes: one line, exit 2, nothing written ------------------------------------------
def _small(capture: dict, dst: Path, frames: int = 3) -> Path:
    """The first `frames` frames of the capture (with its trajectory and models)."""
    src = capture["root"]
    for sub in ("rgb", "depth"):
        (dst / sub).mkdir(parents=True)
        for i in range(frames):
            shutil.copy(src / sub / f"{i:06d}.png", dst / sub / f"{i:06d}.png")
    shutil.copy(src / "camera.json", dst / "camera.json")
    traj = read_tum(src / "trajectory.txt", 30)[:frames]
    (dst / "trajectory.txt").write_text(tum_lines(traj))
    if (src / "models").exists():
        shutil.copytree(src / "models", dst / "models", symlinks=True)
    return dst


def _mm_specs(tmp_path: Path) -> Path:
    d = tmp_path / "specs"
    d.mkdir()
    text = (specs_dir() / "mallet.yaml").read_text()
    (d / "mallet.yaml").write_text(text.replace("mesh: tools/mallet.obj",
                                                "mesh: tools/mallet.obj\nscale: 1000"))
    return d


FAILURES = {
    "an object not in the scene": (
        lambda cap, t: [str(cap), "--objects", "garden_shovel", "--global"],
        "no pose good enough to write"),
    "a mesh in mm instead of m": (
        lambda cap, t: [str(cap), "--objects", "mallet", "--global", "--specs",
                        str(_mm_specs(t))], "looks like millimetres"),
    "an empty depth frame": (
        lambda cap, t: (cv2.imwrite(str(cap / "depth/000001.png"),
                                    np.zeros((480, 640), np.uint16)),
                        [str(cap), "--objects", "mallet", "--global"])[1],
        "frame 1: the depth image is empty"),
    "a trajectory with fewer poses than frames": (
        lambda cap, t: ((cap / "trajectory.txt").write_text(
            "\n".join((cap / "trajectory.txt").read_text().splitlines()[:2]) + "\n"),
            [str(cap), "--objects", "mallet", "--global"])[1],
        "the trajectory has 1 poses for 3 frames"),
    "intrinsics for another image size": (
        lambda cap, t: ((cap / "camera.json").write_text(json.dumps(
            {**json.loads((cap / "camera.json").read_text()), "width": 320,
             "height": 240})), [str(cap), "--objects", "mallet", "--global"])[1],
        "the intrinsics are for 320x240 images but 000000.png is 640x480"),
    "no initial pose and no --global": (
        lambda cap, t: [str(cap), "--objects", "mallet"], "no initial pose for 'mallet'"),
}


@pytest.mark.parametrize("name", list(FAILURES))
def test_failure_modes_say_what_is_wrong_and_write_nothing(name, capture, tmp_path):
    cap = _small(capture, tmp_path / "cap")
    make_args, message = FAILURES[name]
    out = tmp_path / "out"
    res = runner.invoke(app, ["label-icp", *make_args(cap, tmp_path), "--out", str(out)])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and message in lines[0], res.output
    assert not out.exists()


# -- pieces ---------------------------------------------------------------------------------
def test_tum_round_trip_and_the_bop_scene_layout(tmp_path, capture):
    rng = np.random.default_rng(0)
    poses = []
    for _ in range(5):
        T = np.eye(4)
        T[:3, :3] = Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()
        T[:3, 3] = rng.normal(size=3)
        poses.append(T)
    p = tmp_path / "t.txt"
    p.write_text(tum_lines(poses))
    back = read_tum(p, 5)
    assert all(np.allclose(a, b, atol=1e-7) for a, b in zip(poses, back, strict=True))
    with pytest.raises(InputError, match="not of unit length"):
        p.write_text("0 0 0 0 0 0 0 2\n")
        read_tum(p, 1)
    # a BOP scene folder (a label-icp output's, here) reads as a capture with its trajectory
    out = tmp_path / "out"
    _run([str(_small(capture, tmp_path / "cap")), "--objects", "mallet", "--init",
          str(_init(tmp_path, {"truth": {"objects": {
              "mallet": capture["truth"]["objects"]["mallet"]}}}, 0)),
          "--out", str(out)] if "mallet" in capture["names"] else [])
    scene = read_capture(out / "train" / "000000")
    assert scene.layout == "bop" and len(scene) == 3 and scene.trajectory is not None
    first = read_capture(tmp_path / "cap")
    assert np.allclose(scene.K, first.K) and abs(scene.depth_scale - first.depth_scale) < 1e-12
    assert np.allclose(scene.read_depth(1), first.read_depth(1))


def test_keep_spin_keeps_the_reference_spin_about_the_symmetry_axis():
    axis = np.array([0.0, 0.0, 1.0])
    ref = np.eye(4)
    spun = np.eye(4)
    spun[:3, :3] = Rotation.from_euler("zx", [70, 3], degrees=True).as_matrix()
    out = keep_spin(ref, spun, axis)
    assert np.allclose(out[:3, :3] @ axis, spun[:3, :3] @ axis)  # the axis as refined
    angle = np.degrees(np.arccos((np.trace(out[:3, :3]) - 1) / 2))
    assert angle == pytest.approx(3.0, abs=1e-6)  # no spin, only the axis' tilt


def test_observable_step_drops_the_slide_a_flat_face_cannot_see():
    import open3d as o3d
    import trimesh

    from datagen.capture.register import ModelCloud, observable_step

    class _Model:  # what ModelCloud reads of an ObjectModel
        mesh = trimesh.creation.box((0.2, 0.2, 0.01))

    mc = ModelCloud(_Model())  # type: ignore[arg-type]
    g = np.linspace(-0.08, 0.08, 60)
    top = np.stack([*np.meshgrid(g, g), np.full((60, 60), 0.005)], -1).reshape(-1, 3)
    scene = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(top))
    step = np.eye(4)
    step[:3, :3] = Rotation.from_euler("zx", [4, 1], degrees=True).as_matrix()
    step[:3, 3] = [0.003, -0.002, 0.002]
    T, kept = observable_step(scene, mc, np.eye(4), step)
    assert kept == 3  # along the normal and the two tilts; not the slides and the spin
    assert np.allclose(T[:3, 3], [0, 0, 0.002], atol=2e-4)
    tilt = Rotation.from_matrix(T[:3, :3]).as_euler("zyx", degrees=True)
    assert abs(tilt[0]) < 0.1 and abs(tilt[2] - 1) < 0.1


def test_keep_spin_keeps_an_offset_axis_in_place():
    axis, c = np.array([0.0, 0.0, 1.0]), np.array([0.002, -0.001, 0.0])
    ref = np.eye(4)
    spun = np.eye(4)
    spun[:3, :3] = Rotation.from_euler("z", 40, degrees=True).as_matrix()
    spun[:3, 3] = c - spun[:3, :3] @ c + [0.01, 0, 0]  # spun about the offset axis, moved
    out = keep_spin(ref, spun, axis, c)
    assert np.allclose(out[:3, :3], np.eye(3))
    assert np.allclose(out[:3, :3] @ c + out[:3, 3], spun[:3, :3] @ c + spun[:3, 3])


def test_point_pairs_picked_on_the_fused_scene_initialise_a_fit(capture, tmp_path):
    """--fuse-only writes the scene to click on; pairs clicked a few mm off still converge."""
    import open3d as o3d

    cap = _small(capture, tmp_path / "cap", frames=6)
    res = runner.invoke(app, ["label-icp", str(cap), "--fuse-only", "--out",
                              str(tmp_path / "fused")])
    assert res.exit_code == 0, res.output
    cloud = o3d.io.read_point_cloud(str(tmp_path / "fused" / "scene.ply"))
    assert len(cloud.points) > 10_000 and cloud.has_colors()
    assert not (tmp_path / "fused" / "train").exists()
    name = capture["names"][0]
    model = load_named(specs_dir(), [name], capture["models"])[name]
    T = np.asarray(capture["truth"]["objects"][name])
    rng = np.random.default_rng(7)
    v = np.asarray(model.mesh.vertices)
    picks = v[[int(np.argmin(v[:, 0])), int(np.argmax(v[:, 0])), int(np.argmax(v[:, 1])),
               int(np.argmin(v[:, 2]))]]
    scene_pts = picks @ T[:3, :3].T + T[:3, 3] + rng.normal(scale=0.004, size=picks.shape)
    (tmp_path / "init.yaml").write_text(yaml.safe_dump(
        {name: {"pairs": [[a.tolist(), b.tolist()] for a, b in zip(picks, scene_pts,
                                                                    strict=True)]}}))
    out = tmp_path / "out"
    _run([str(cap), "--objects", name, "--init", str(tmp_path / "init.yaml"), "--out",
          str(out), *_models_args(capture)])
    man = json.loads((out / "dataset.json").read_text())
    assert man["objects"][name]["init"] == "pairs"
    assert _errors(out, {**capture, "names": [name]})[name] < 5.0
    assert (out / "scene.ply").is_file()


def test_a_refused_object_is_left_out_and_the_others_written(capture, tmp_path):
    """Partial results: the object that is not in the scene is named on stderr with its
    reason and listed in dataset.json's `refused`; the mallet and the spatula are written,
    exit 0. With --strict the same run is refused whole and writes nothing. (The spatula is
    named: left unnamed, its blade and handle are where a garden shovel fits.)"""
    cap = _small(capture, tmp_path / "cap")
    out = tmp_path / "out"
    args = [str(cap), "--objects", "mallet,spatula,garden_shovel", "--global", "--out",
            str(out)]
    res = runner.invoke(app, ["label-icp", *args])
    assert res.exit_code == 0, res.output
    assert "refused 'garden_shovel': no pose good enough to write (" in res.output
    man = json.loads((out / "dataset.json").read_text())
    assert list(man["objects"]) == ["mallet", "spatula"]
    [r] = man["refused"]
    assert r["name"] == "garden_shovel" and r["failed"]  # the gates its best pose failed
    assert all(g in r["reason"] for g in r["failed"]) and r["T_world_obj"] is not None
    gt = json.loads((out / "train/000000/scene_gt.json").read_text())
    ids = [m.id for m in load_named(specs_dir(), ["mallet", "spatula"]).values()]
    assert all(sorted(e["obj_id"] for e in v) == sorted(ids) for v in gt.values())
    strict = tmp_path / "strict"
    res = runner.invoke(app, ["label-icp", *args[:-1], str(strict), "--strict"])
    assert res.exit_code == 2 and "--strict: nothing written" in res.output, res.output
    assert not strict.exists()


def test_a_non_empty_out_is_refused_before_fusion_and_overwrite_replaces_it(capture,
                                                                           tmp_path):
    cap = _small(capture, tmp_path / "cap")
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("x")
    args = [str(cap), "--objects", "mallet", "--global", "--out", str(out)]
    res = runner.invoke(app, ["label-icp", *args])
    assert res.exit_code == 2 and "pass --overwrite" in res.output, res.output
    assert (out / "old.txt").exists() and not (out / "dataset.json").exists()
    res = runner.invoke(app, ["label-icp", *args, "--overwrite"])  # not datagen's: kept
    assert res.exit_code == 2 and "replaces only a folder datagen wrote" in res.output
    assert (out / "old.txt").exists() and not (out / "dataset.json").exists()
    (out / "old.txt").unlink()
    _run(args)
    (out / "old.txt").write_text("x")  # a label-icp output, with a file added
    _run([*args, "--overwrite"])
    assert not (out / "old.txt").exists() and (out / "dataset.json").is_file()
    assert not (out / ".done").exists()


# -- verification terms on constructed scenes ------------------------------------------------
def _cup():
    import trimesh

    wall = trimesh.creation.annulus(r_min=0.036, r_max=0.04, height=0.09, sections=48)
    wall.apply_translation([0, 0, 0.045 + 0.004])
    bottom = trimesh.creation.cylinder(radius=0.04, height=0.004, sections=48)
    bottom.apply_translation([0, 0, 0.002])
    return trimesh.util.concatenate([wall, bottom])


def _box():
    import trimesh

    m = trimesh.creation.box(extents=(0.12, 0.08, 0.05))
    m.apply_translation([0, 0, 0.025])
    return m


def _one_frame(mesh, T_world_obj):  # noqa: ANN001, ANN202
    """A 640x480 depth frame of `mesh` at T_world_obj on a table (z = 0), seen from 0.6 m
    at 50 degrees elevation; the capture, its trajectory, depth and the table plane."""
    import open3d as o3d
    import trimesh

    from datagen.capture.reader import Capture
    from datagen.geometry.se3 import look_at

    scene = o3d.t.geometry.RaycastingScene()
    table = trimesh.creation.box(extents=(2, 2, 0.02))
    table.apply_translation([0, 0, -0.01])
    for m, T in ((table, np.eye(4)), (mesh, T_world_obj)):
        v = np.asarray(m.vertices) @ T[:3, :3].T + T[:3, 3]
        scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)),
                            o3d.core.Tensor(np.asarray(m.faces, np.uint32)))
    K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    e = np.radians(50)
    T_wc = look_at(np.array([0.6 * np.cos(e), 0.0, 0.6 * np.sin(e)]), np.zeros(3))
    rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
        o3d.core.Tensor(K), o3d.core.Tensor(np.linalg.inv(T_wc)), 640, 480)
    t = scene.cast_rays(rays)["t_hit"].numpy()
    dirs = rays.numpy()[..., 3:]
    z_axis = T_wc[:3, 2]
    depth = np.where(np.isfinite(t), t * (dirs @ z_axis), 0).astype(np.float32)
    cap = Capture(Path("."), [Path("0.png")], [Path("0.png")], K, 640, 480, 1e-3, [T_wc],
                  None, "capture")
    return cap, [T_wc], {0: depth}, np.array([0.0, 0.0, 1.0, 0.0])


def _verify(mesh, T_true, T_tested):  # noqa: ANN001
    from types import SimpleNamespace

    from datagen.capture.register import ModelCloud
    from datagen.capture.verify import FrameCache, Views, verify

    cap, poses, depth, plane = _one_frame(mesh, T_true)
    return verify(ModelCloud(SimpleNamespace(mesh=mesh)), T_tested,
                  Views(cap, poses, FrameCache(cap, depth, colour=False), plane))


def test_a_flipped_cup_floats_where_the_sensor_saw_into_it():
    """Upside down, the cup's bottom hangs in front of the inside the sensor measured:
    free-space violations; upright the same depth confirms it without any. (Seen from
    50 degrees its walls agree either way: 12 % of the seen surface is violated, under the
    default gate of 20 %; the confidence still ranks the upright pose first.)"""
    cup = _cup()
    up = np.eye(4)
    flipped = np.diag([1.0, -1.0, -1.0, 1.0])
    flipped[2, 3] = 0.094
    e = _verify(cup, up, up)
    assert e.coverage > 0.9 and e.free_space < 0.02
    f = _verify(cup, up, flipped)
    assert f.free_space > 0.1 and f.coverage * (1 - f.free_space) < \
        0.8 * e.coverage * (1 - e.free_space)


def test_a_slid_box_is_seen_through():
    box = _box()
    truth = np.eye(4)
    slid = np.eye(4)
    slid[1, 3] = 0.05  # 5 cm along the table
    e = _verify(box, truth, truth)
    assert e.coverage > 0.95 and e.free_space < 0.02
    s = _verify(box, truth, slid)
    assert s.free_space > 0.3 and s.coverage < 0.7


def test_a_box_slid_1_cm_passes_coverage_and_free_space_but_not_its_silhouette():
    """Slid 1 cm, 87 % of the box is still confirmed and little is seen through, yet the
    model's silhouette now runs across the real box's top, where the depth has no edge:
    the silhouette term falls under the default gate, the true pose's stays near 1."""
    from datagen.jobs.label_icp import IcpConfig

    gates = IcpConfig(capture="/", objects=["x"])
    box = _box()
    truth, slid = np.eye(4), np.eye(4)
    slid[1, 3] = 0.01
    e = _verify(box, truth, truth)
    s = _verify(box, truth, slid)
    assert e.silhouette > 0.9
    assert s.coverage > gates.min_coverage and s.free_space < gates.max_free_space
    assert s.silhouette < gates.min_silhouette
    assert s.silhouette * s.coverage * (1 - s.free_space) < 0.5 * e.coverage * e.silhouette


def test_colour_agreement_counts_points_whose_colour_holds_across_frames():
    from datagen.capture.verify import _colour_agreement

    rng = np.random.default_rng(0)
    idx = np.arange(200)
    base = rng.uniform(0, 255, (200, 3)).astype(np.float32)
    same = [(idx, base + rng.normal(0, 3, base.shape).astype(np.float32)) for _ in range(4)]
    assert _colour_agreement(same, 200) == 1.0
    moved = [(idx, rng.uniform(0, 255, (200, 3)).astype(np.float32)) for _ in range(4)]
    assert _colour_agreement(moved, 200) < 0.1
    assert _colour_agreement(same[:1], 200) is None  # one frame: no evidence


def test_the_table_is_no_evidence_for_an_object_sunk_into_it():
    """A box lying in the table plane (a banana 'confirmed' by the table's own depth):
    its points within 1 cm of the plane count neither way, the rest floats in front of
    the measured table."""
    box = _box()
    sunk = np.eye(4)
    sunk[2, 3] = -0.04  # only the top centimetre above the table
    empty = np.eye(4)
    empty[0, 3] = 5.0  # the scene without the box in view
    e = _verify(box, empty, sunk)
    assert e.coverage < 0.2
    from types import SimpleNamespace

    from datagen.capture.register import ModelCloud
    from datagen.capture.verify import FrameCache, Views, verify

    cap, poses, depth, _ = _one_frame(box, empty)
    no_plane = verify(ModelCloud(SimpleNamespace(mesh=box)), sunk,
                      Views(cap, poses, FrameCache(cap, depth, colour=False)))
    assert no_plane.coverage > e.coverage  # without the plane rule the table confirms it


def test_two_objects_cannot_fill_the_same_space():
    from types import SimpleNamespace

    from datagen.capture.register import ModelCloud, overlap

    mc = ModelCloud(SimpleNamespace(mesh=_box()))
    here, beside, into = np.eye(4), np.eye(4), np.eye(4)
    beside[0, 3] = 0.121  # touching, side by side
    into[0, 3] = 0.06  # half inside
    assert overlap(mc, beside, mc, here) == 0.0
    assert overlap(mc, into, mc, here) > 0.05  # its face inside the other


def test_a_ycbv_video_folder_reads_as_a_capture_and_a_broken_meta_file_is_one_line(
        capture, tmp_path):
    """NNNNNN-color/-depth/-meta.mat: K, factor_depth and the world-to-camera trajectory
    from the meta files; a truncated meta file is refused in one line, exit 2."""
    from scipy.io import savemat

    from datagen.geometry.se3 import inv_T

    src = read_capture(capture["root"])
    video = tmp_path / "data" / "0007"
    video.mkdir(parents=True)
    for i in range(2):
        shutil.copy(src.rgb[i], video / f"{i + 1:06d}-color.png")
        d = np.round(src.read_depth(i) * 10000).astype(np.uint16)  # factor_depth 10000
        cv2.imwrite(str(video / f"{i + 1:06d}-depth.png"), d)
        savemat(str(video / f"{i + 1:06d}-meta.mat"), {
            "intrinsic_matrix": src.K, "factor_depth": np.array([[10000.0]]),
            "rotation_translation_matrix": inv_T(src.trajectory[i])[:3]})
    cap = read_capture(video)
    assert cap.layout == "ycbv" and len(cap) == 2 and cap.frame_id(1) == 2
    assert np.allclose(cap.trajectory[1], src.trajectory[1])
    assert abs(cap.depth_scale - 1e-4) < 1e-12
    (video / "000002-meta.mat").write_bytes((video / "000002-meta.mat").read_bytes()[:100])
    out = tmp_path / "out"
    res = runner.invoke(app, ["label-icp", str(video), "--objects", "mallet", "--global",
                              "--out", str(out)])
    line = "000002-meta.mat: cannot be read as a MATLAB file"
    assert res.exit_code == 2 and line in res.output, res.output
    assert not out.exists()


def test_the_same_capture_gives_the_same_poses_on_every_run(capture, tmp_path):
    """open3d sums in parallel in an order that changes from run to run (ICP made poses
    0.6 mm apart of it), and its parallel RANSAC gave another support plane of the same
    seed when the other core was busy (poses 26 um apart); registration and the plane fit
    run on one open3d thread since. Two runs now write the same poses to the bit, refuse
    the same objects and fuse the same scene (this failed 2 runs in 4 beside a busy core
    before the plane fit ran on one thread)."""
    cap = _small(capture, tmp_path / "cap")
    init = _init(tmp_path, capture, 2)
    outs = [tmp_path / f"out{k}" for k in (1, 2)]
    for out in outs:
        _run([str(cap), "--objects", ",".join(capture["names"]), "--init", str(init),
              "--out", str(out), *_models_args(capture)])
    a, b = (json.loads((out / "dataset.json").read_text()) for out in outs)
    assert list(a["objects"]) == list(b["objects"]) and a["refused"] == b["refused"]
    for name, o in a["objects"].items():
        assert o["T_world_obj"] == b["objects"][name]["T_world_obj"], name
    assert (outs[0] / "scene.ply").read_bytes() == (outs[1] / "scene.ply").read_bytes()
