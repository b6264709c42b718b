"""label-icp on real YCB-Video clips (../shared/data/ycbv_real: Asus Xtion depth, the real
meshes, the dataset's GT), read as YCB-Video video folders: per clip and mode the ADD-S of
every written pose against the GT, none more than 10 mm off. Skipped without the data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from real_clips import clip_truth as _truth
from real_clips import write_guesses as _init
from scipy.spatial import cKDTree
from typer.testing import CliRunner

from datagen.capture.reader import read_capture, read_tum
from datagen.cli import app
from datagen.geometry.se3 import inv_T

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ycbv_real"
pytestmark = pytest.mark.skipif(not (REAL / "data" / "0000").is_dir(),
                                reason=f"needs the real YCB-Video clips in {REAL}")
runner = CliRunner()


def _gt_agrees_with_depth(clip: Path, name: str, T_cam_obj: np.ndarray) -> float:
    """Median |model depth - real depth| (mm) of the model points the first frame sees."""
    cap = read_capture(clip)
    depth = cap.read_depth(0)
    pts = np.loadtxt(REAL / "models" / name / "points.xyz")
    p = pts @ T_cam_obj[:3, :3].T + T_cam_obj[:3, 3]
    uv = (p @ cap.K.T)[:, :2] / p[:, 2:]
    u, v = np.round(uv).astype(int).T
    ok = (u >= 0) & (u < cap.width) & (v >= 0) & (v < cap.height)
    d = depth[v[ok], u[ok]]
    res = (d - p[ok, 2])[(d > 0) & (np.abs(d - p[ok, 2]) < 0.02)]
    return float(np.median(np.abs(res)) * 1000)


def test_the_gt_of_the_shared_clips_agrees_with_their_depth():
    """The dataset GT has errors of its own: before trusting it as truth, each object's
    GT surface must sit on the real depth (median |residual| of the model points within
    2 cm of the measured depth, Xtion noise included). Measured: 0.8-3.5 mm for all seven
    objects of the two clips, so none is excluded."""
    for clip in ("0000", "0001"):
        _, poses = _truth(REAL / "data" / clip)
        for name, T in poses.items():
            assert _gt_agrees_with_depth(REAL / "data" / clip, name, T) < 5.0, (clip, name)


@pytest.mark.parametrize("clip, mode, at_least", [
    ("0001", "given", 4),       # master chef can, cracker box, sugar box, mustard
    ("0000", "estimated", 3),   # gelatin box, mug, foam brick; trajectory by odometry
    ("0000", "global", 2),      # no guess: the mug is refused (free space 0.22), not written
])
def test_real_clip_no_written_pose_is_more_than_10_mm_off(clip, mode, at_least, tmp_path):
    folder = REAL / "data" / clip
    T_wc0, poses = _truth(folder)
    out = tmp_path / "out"
    args = ["label-icp", str(folder), "--objects", ",".join(poses), "--out", str(out)]
    if mode == "global":
        args.append("--global")
    else:
        args += ["--init", str(_init(tmp_path / "init.yaml", T_wc0, poses, seed=0))]
    if mode == "estimated":
        args.append("--ignore-trajectory")
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    man = json.loads((out / "dataset.json").read_text())
    assert man["capture"]["layout"] == "ycbv"
    assert man["trajectory"]["source"] == ("estimated" if mode == "estimated" else "given")
    T_w0 = read_tum(out / "trajectory.txt", 1)[0]
    errors = {}
    for name, o in man["objects"].items():
        pts = np.loadtxt(REAL / "models" / name / "points.xyz")
        Te = inv_T(T_w0) @ np.asarray(o["T_world_obj"])
        Tg = poses[name]
        pe, pg = pts @ Te[:3, :3].T + Te[:3, 3], pts @ Tg[:3, :3].T + Tg[:3, 3]
        errors[name] = 1000 * float(cKDTree(pe).query(pg)[0].mean())
    assert len(errors) >= at_least, (errors, man["refused"])
    assert max(errors.values()) < 10.0, errors
    assert len(errors) + len(man["refused"]) == len(poses)
    scene_gt = json.loads((out / "train/000000/scene_gt.json").read_text())
    assert min(int(k) for k in scene_gt) == 1  # im_id: the YCB-Video frame number


def test_eval_poses_scores_a_label_icp_run_against_the_dataset_gt(tmp_path):
    """`datagen eval poses YCBV_ROOT LABEL_ICP_OUT`: the run's BOP scene as predictions,
    matched to the video's frames (the other video is not counted as missed)."""
    folder = REAL / "data" / "0000"
    T_wc0, poses = _truth(folder)
    out = tmp_path / "icp"
    res = runner.invoke(app, ["label-icp", str(folder), "--objects", ",".join(poses),
                              "--init", str(_init(tmp_path / "init.yaml", T_wc0, poses, 1)),
                              "--out", str(out)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["eval", "poses", str(REAL), str(out), "--out",
                              str(tmp_path / "report.json")])
    assert res.exit_code == 0, res.output
    rep = json.loads((tmp_path / "report.json").read_text())["poses"]
    assert set(rep["per_object"]) == set(poses)  # only video 0000's objects
    assert rep["predictions_not_in_ground_truth"] == 0
    for name, row in rep["per_object"].items():
        assert row["missed"] == 0 and row["adds_mean_mm"] < 10, (name, row["missed"],
                                                                  row["adds_mean_mm"])


def test_concave_and_thin_walled_real_meshes_do_not_slide_or_flip(tmp_path):
    """The real YCB-Video bowl, mug and pitcher (open, thin-walled, concave) in a synthetic
    capture with Kinect-style depth, from guesses 3 cm / 20 degrees off: each within 5 mm
    ADD-S in every frame, scored by `eval poses` against the capture's truth.json."""
    names = "024_bowl,025_mug,019_pitcher_base"
    cap, out = tmp_path / "cap", tmp_path / "out"
    res = runner.invoke(app, ["sample-dataset", str(cap), "--layout", "capture", "--objects",
                              names, "--models", str(REAL / "models"), "--frames", "12"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["label-icp", str(cap), "--objects", names, "--models",
                              str(REAL / "models"), "--init", str(cap / "init_guess.yaml"),
                              "--out", str(out)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["eval", "poses", str(cap), str(out), "--symmetric", "none",
                              "--out", str(tmp_path / "eval.json")])
    assert res.exit_code == 0, res.output
    rows = json.loads((tmp_path / "eval.json").read_text())["poses"]["per_object"]
    assert set(rows) == set(names.split(","))
    for name, r in rows.items():
        assert r["n"] == 12 and r["missed"] == 0, (name, r)
        assert r["adds_mean_mm"] < 5.0, (name, r)


def _staged(out: Path, poses: dict[str, np.ndarray], frames: int = 8) -> dict:
    """A synthetic capture of the real YCB-Video meshes set at `poses` (T_world_obj, the
    table top z = 0) with Xtion depth (datagen.scene.depth_noise: edge shadows, holes, noise)
    over a 300-degree orbit; its truth (world = the first camera)."""
    from datagen.jobs.sample_capture import make_capture

    return make_capture(out, list(poses), frames=frames, models_dirs=[REAL / "models"],
                        noise="xtion", placed=poses)


def _placed(yaw_deg: float, x: float, y: float, z: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    T[:3, 3] = x, y, z
    return T


def _adds_mm(name: str, T_a: np.ndarray, T_b: np.ndarray) -> float:
    pts = np.loadtxt(REAL / "models" / name / "points.xyz")
    pa, pb = pts @ T_a[:3, :3].T + T_a[:3, 3], pts @ T_b[:3, :3].T + T_b[:3, 3]
    return 1000 * float(cKDTree(pa).query(pb)[0].mean())


def _label(cap: Path, out: Path, names: list[str], *extra: str) -> dict:
    res = runner.invoke(app, ["label-icp", str(cap), "--objects", ",".join(names),
                              "--models", str(REAL / "models"), "--out", str(out), *extra])
    assert res.exit_code == 0, res.output
    return json.loads((out / "dataset.json").read_text())


def test_a_thin_marker_lying_against_a_box_is_written(tmp_path):
    """The large marker (2 cm across) lying 4 mm from a cracker box's side, Xtion depth,
    guesses 3 cm / 20 degrees off: the box's face no longer pulls the marker's ICP onto
    itself (the objects placed are taken out of the scene the next one is refined on), and
    where the marker touches the box the box's surface is no evidence that the marker
    reaches further (as the table is not at the contact line). Before: refused (silhouette
    0.13-0.42, free space up to 0.35). Now within 5 mm ADD-S."""
    cap = tmp_path / "cap"
    truth = _staged(cap, {"003_cracker_box": _placed(0, 0, 0, 0.112),
                          "040_large_marker": _placed(0, 0.051, 0.0, 0.0105)})
    man = _label(cap, tmp_path / "out", list(truth["objects"]), "--init",
                 str(cap / "init_guess.yaml"))
    assert man["refused"] == [], man["refused"]
    for name, o in man["objects"].items():
        err = _adds_mm(name, np.asarray(o["T_world_obj"]), np.asarray(truth["objects"][name]))
        assert err < 5.0, (name, err)


def test_an_upright_bowl_found_without_a_guess_beside_objects_placed_from_guesses(tmp_path):
    """The YCB-Video bowl upright (thin-walled, open) with the marker lying in it, a cracker
    box touching it and a wood block behind; the box and the block from guesses, the bowl
    with --global (no guess). Before: "no hypothesis" (every pose RANSAC gave was dropped
    against the objects placed). Now the bowl is refined on the scene the placed objects do
    not explain, its best starts polished, and written within 5 mm ADD-S."""
    from datagen.jobs.sample_capture import perturbed_init

    cap = tmp_path / "cap"
    truth = _staged(cap, {"024_bowl": _placed(0, 0, 0, 0.0245),
                          "040_large_marker": _placed(30, 0, 0, 0.02),
                          "003_cracker_box": _placed(0, 0.12, 0, 0.112),
                          "036_wood_block": _placed(10, -0.03, 0.14, 0.12)})
    boxes = ["003_cracker_box", "036_wood_block"]
    init = tmp_path / "init.yaml"
    init.write_text(yaml.safe_dump(perturbed_init({n: truth["objects"][n] for n in boxes})))
    man = _label(cap, tmp_path / "out", [*boxes, "024_bowl"], "--init", str(init), "--global")
    assert "024_bowl" in man["objects"], man["refused"]
    for name, o in man["objects"].items():
        err = _adds_mm(name, np.asarray(o["T_world_obj"]), np.asarray(truth["objects"][name]))
        assert err < 5.0, (name, err)
