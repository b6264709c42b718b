"""Our outputs in the consumers users train and evaluate with, where they are installed here:
bop_toolkit (tests/bop_toolkit_check.py, run under the Python named by BOP_TOOLKIT_PYTHON,
or this one when it imports bop_toolkit_lib). FiftyOne and torchvision on the output of
every command are in test_contract.py; pycocotools everywhere."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from helpers import consumer_python

from datagen.jobs.render import run_render
from datagen.jobs.validate import validate
from datagen.scene.config import RenderConfig

HERE = Path(__file__).parent


@pytest.mark.parametrize("delta", [None, 15.0])
def test_bop_toolkit_reads_the_render_tree_and_recomputes_its_gt_info(tmp_path, delta):
    py = consumer_python("BOP_TOOLKIT_PYTHON", "bop_toolkit_lib.rendering.renderer_vispy")
    if py is None:
        pytest.skip("bop_toolkit is not installed (set BOP_TOOLKIT_PYTHON to a Python that "
                    "has it)")
    out = tmp_path / "ds"
    run_render(RenderConfig(scenes=2, views=3, width=320, height=240,
                            bop_targets=True, bop_visib_delta=delta), out, seed=3)
    assert validate(out).summary() == []
    args = [py, str(HERE / "bop_toolkit_check.py"), str(out)]
    if delta is not None:
        args += ["--delta", str(delta)]
    res = subprocess.run(args, capture_output=True, text=True,
                         env={**os.environ, "EGL_PLATFORM": "surfaceless"})
    assert res.returncode == 0, res.stderr[-3000:]
    stats = json.loads(res.stdout.strip().splitlines()[-1])
    assert stats["instances"] > 10 and stats["targets"] > 0
    assert stats["outside_instances"] > 0  # objects cut by the border are in the check


def test_contiguous_ids_number_object_categories_densely_and_keep_the_spec_id(tmp_path):
    from helpers import gt_as_detections_ap
    from typer.testing import CliRunner

    from datagen.cli import app

    out = tmp_path / "ds"
    res = CliRunner().invoke(app, ["render", "--out", str(out), "--scenes", "2", "--views",
                                   "1", "--resolution", "160x120",
                                   "--contiguous-ids"])
    assert res.exit_code == 0, res.output
    data = json.loads((out / "coco/objects.json").read_text())
    cats = data["categories"]
    assert [c["id"] for c in cats] == list(range(1, len(cats) + 1))
    assert [c["object_id"] for c in cats] == [101, 102, 103, 104, 105]
    spec_of = {c["id"]: c["object_id"] for c in cats}
    gt = json.loads((out / "train_pbr/000000/scene_gt.json").read_text())
    for a in data["annotations"]:
        im = next(i for i in data["images"] if i["id"] == a["image_id"])
        if im["scene_id"] == 0:
            assert gt[str(im["im_id"])][a["gt_index"]]["obj_id"] == spec_of[a["category_id"]]
    assert validate(out).summary() == []
    assert gt_as_detections_ap(out / "coco/objects.json") == pytest.approx(1.0)


def _refer_python() -> str | None:
    """The Python named by REFER_PYTHON when refer.py (lichengunc/refer) is on its path."""
    py = os.environ.get("REFER_PYTHON")
    if not py:
        return None
    ok = subprocess.run([py, "-c", "import importlib.util, sys; "
                         "sys.exit(importlib.util.find_spec('refer') is None)"],
                        capture_output=True)
    return py if ok.returncode == 0 else None


def test_the_real_refer_py_loads_every_ref_of_a_render_and_a_parts_from_poses_output(
        tmp_path):
    """refer.py's REFER and getMask on every object and part ref of a render and of a
    parts-from-poses output: each mask the size of its image, its pixels the annotation's
    area (refer.py reads segmentation[0]: the RLE must come in a list)."""
    py = _refer_python()
    if py is None:
        pytest.skip("refer.py is not installed (set REFER_PYTHON to a Python that has "
                    "lichengunc/refer's refer.py on its path)")
    from typer.testing import CliRunner

    from datagen.cli import app
    from datagen.jobs.sample_dataset import make_sample

    runner = CliRunner()
    render = tmp_path / "render"
    res = runner.invoke(app, ["render", "--out", str(render), "--scenes", "4", "--views", "2",
                              "--resolution", "320x240", "--refer"])
    assert res.exit_code == 0, res.output
    make_sample(tmp_path / "ycbv", "ycbv", scenes=2, frames_per_scene=2, seed=1,
                renderer="tiny")
    pfp = tmp_path / "pfp"
    res = runner.invoke(app, ["parts-from-poses", str(tmp_path / "ycbv"), "--out", str(pfp)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["refer", str(pfp)])
    assert res.exit_code == 0, res.output
    roots = [r / "refer" / sub for r in (render, pfp) for sub in ("", "refcoco_parts")]
    res = subprocess.run([py, str(HERE / "refer_check.py"), *map(str, roots)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-3000:]
    stats = json.loads(res.stdout.strip().splitlines()[-1])
    written = sum(json.loads((r / "refer/manifest.json").read_text())["refs"] +
                  json.loads((r / "refer/manifest.json").read_text())["part_refs"]
                  for r in (render, pfp))
    assert stats["refs"] == written > 20
    assert stats["masks_equal_area"] == stats["refs"] and stats["empty"] == 0


def _bop_scripts(py: str) -> Path | None:
    """bop_toolkit's scripts folder: BOP_TOOLKIT_SCRIPTS, else the `scripts` package its
    pip install puts beside bop_toolkit_lib."""
    if os.environ.get("BOP_TOOLKIT_SCRIPTS"):
        d = Path(os.environ["BOP_TOOLKIT_SCRIPTS"])
    else:
        res = subprocess.run([py, "-c", "import scripts; print(list(scripts.__path__)[0])"],
                             capture_output=True, text=True)
        d = Path(res.stdout.strip()) if res.returncode == 0 else Path("/nonexistent")
    return d if (d / "calc_gt_info.py").is_file() else None


ERRORS = [  # eval_bop19_pose.py's own list, with a VSD delta for the new dataset
    {"n_top": -1, "type": "vsd", "vsd_deltas": {"tools": 15},
     "vsd_taus": [round(0.05 * k, 2) for k in range(1, 11)],
     "vsd_normalized_by_diameter": True,
     "correct_th": [[round(0.05 * k, 2)] for k in range(1, 11)]},
    {"n_top": -1, "type": "mssd", "correct_th": [[round(0.05 * k, 2)] for k in range(1, 11)]},
    {"n_top": -1, "type": "mspd", "correct_th": [[5 * k] for k in range(1, 11)]},
]


def test_bop_toolkits_own_scripts_run_on_a_render_tree_and_score_as_eval_poses(tmp_path):
    """bop_toolkit's scripts, unpatched but for `datagen bop-register` and the `p` entries
    a user sets (dataset, split, split type; modality and sensor None; the VSD delta):
    calc_gt_info.py recomputes our scene_gt_info, enumerate_test_targets.py our targets,
    vis_poses.py draws every image, and eval_bop19_pose.py (eval_calc_errors.py +
    eval_calc_scores.py) scores perturbed GT poses as `datagen eval poses --bop` does."""
    import numpy as np
    from scipy.spatial.transform import Rotation
    from typer.testing import CliRunner

    from datagen.cli import app

    py = consumer_python("BOP_TOOLKIT_PYTHON", "bop_toolkit_lib.dataset_params")
    scripts = _bop_scripts(py) if py else None
    if py is None or scripts is None:
        pytest.skip("bop_toolkit is not installed (set BOP_TOOLKIT_PYTHON to a Python that "
                    "has it, and BOP_TOOLKIT_SCRIPTS to its scripts/ if they are elsewhere)")
    datasets = tmp_path / "bop"
    tree = datasets / "tools"
    run_render(RenderConfig(scenes=2, views=3, width=320, height=240, bop_targets=True,
                            bop_visib_delta=15.0), tree, seed=3)
    ours_info = {p.parent.name: json.loads(p.read_text())
                 for p in tree.glob("train_pbr/*/scene_gt_info.json")}
    ours_targets = json.loads((tree / "test_targets_bop19.json").read_text())
    # the registration goes into a copy of the toolkit's library, put first on the path
    lib = tmp_path / "lib"
    src = subprocess.run([py, "-c", "import os, bop_toolkit_lib as b; "
                          "print(os.path.dirname(b.__file__))"], capture_output=True,
                         text=True).stdout.strip()
    import shutil

    shutil.copytree(src, lib / "bop_toolkit_lib")
    res = CliRunner().invoke(app, ["bop-register", str(tree), "--toolkit", str(lib)])
    assert res.exit_code == 0, res.output
    env = {**os.environ, "PYTHONPATH": str(lib), "BOP_PATH": str(datasets),
           "EGL_PLATFORM": "surfaceless", "PATH": f"{Path(py).parent}:{os.environ['PATH']}"}

    def run(script: str, overrides: dict, *args: str) -> None:
        r = subprocess.run([py, str(HERE / "bop_toolkit_run.py"), str(scripts / script),
                            json.dumps(overrides), *args], capture_output=True, text=True,
                           env=env, cwd=tmp_path)
        assert r.returncode == 0, (script, r.stderr[-3000:])

    split = {"dataset": "tools", "dataset_split": "train", "dataset_split_type": "pbr",
             "datasets_path": str(datasets)}
    run("enumerate_test_targets.py", {**split, "test_targets_filename": "toolkit.json"})
    theirs = json.loads((tree / "toolkit.json").read_text())
    assert sorted(map(json.dumps, theirs)) == sorted(map(json.dumps, ours_targets))
    run("calc_gt_info.py", {**split, "modality": None, "sensor": None, "delta": 15,
                            "renderer_type": "vispy"})
    rel = []
    for scene, info in ours_info.items():
        recomputed = json.loads((tree / "train_pbr" / scene / "scene_gt_info.json").read_text())
        for im, insts in info.items():
            for a, b in zip(insts, recomputed[im], strict=True):
                rel.append(abs(a["px_count_visib"] - b["px_count_visib"]) /
                           max(b["px_count_visib"], 1))
    assert np.median(rel) < 0.02 and np.percentile(rel, 90) < 0.06, sorted(rel)[-5:]
    for scene, info in ours_info.items():  # our own, for the scoring below
        (tree / "train_pbr" / scene / "scene_gt_info.json").write_text(json.dumps(info))
    vis = tmp_path / "vis"
    r = subprocess.run([py, str(scripts / "vis_poses.py"), "gt", "--datasets_path",
                        str(datasets), "--dataset", "tools", "--dataset_split", "train",
                        "--dataset_split_type", "pbr", "--vis_path", str(vis),
                        "--renderer_type", "vispy"], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert len(list(vis.rglob("*_overlay.jpg"))) == 6
    # predictions: every GT pose moved up to 15 mm and turned up to 10 degrees
    rng = np.random.default_rng(0)
    rows = ["scene_id,im_id,obj_id,score,R,t,time"]
    for gt_path in sorted(tree.glob("train_pbr/*/scene_gt.json")):
        for im, entries in json.loads(gt_path.read_text()).items():
            for e in entries:
                axis = rng.normal(size=3)
                R = Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.radians(10) *
                                         rng.uniform()).as_matrix() @ \
                    np.reshape(e["cam_R_m2c"], (3, 3))
                d = rng.normal(size=3)
                t = np.asarray(e["cam_t_m2c"]) + d / np.linalg.norm(d) * 15 * rng.uniform()
                rows.append(f"{int(gt_path.parent.name)},{im},{e['obj_id']},1.0,"
                            f"{' '.join(f'{v:.9f}' for v in R.ravel())},"
                            f"{' '.join(f'{v:.5f}' for v in t)},-1")
    results = tmp_path / "results"
    results.mkdir()
    csv = results / "noise_tools-train-pbr.csv"  # METHOD_DATASET-SPLIT-TYPE, as BOP parses
    csv.write_text("\n".join(rows) + "\n")
    run("eval_bop19_pose.py", {"errors": ERRORS, "result_filenames": [csv.name],
                               "results_path": str(results), "eval_path": str(tmp_path / "ev"),
                               "num_workers": 1})
    bop: dict[str, dict] = {}
    for err in ("vsd", "mssd", "mspd"):
        files = sorted((tmp_path / "ev" / csv.stem).glob(f"error={err}_*/scores_th=*.json"))
        assert len(files) == (100 if err == "vsd" else 10), files
        scores = [json.loads(f.read_text()) for f in files]
        bop[err] = {"all": 100 * float(np.mean([s["recall"] for s in scores])),
                    **{o: 100 * float(np.mean([s["obj_recalls"][o] for s in scores]))
                       for o in scores[0]["obj_recalls"]}}
    res = CliRunner().invoke(app, ["eval", "poses", str(tree), str(csv), "--bop", "--out",
                                   str(tmp_path / "ours.json")])
    assert res.exit_code == 0, res.output
    ours = json.loads((tmp_path / "ours.json").read_text())["poses"]
    ids = {c["name"]: str(c["id"]) for c in json.loads(
        (tree / "coco/objects.json").read_text())["categories"]}
    for err, key, tol in (("mssd", "mssd_recall", 1e-3), ("mspd", "mspd_recall", 1e-3),
                          ("vsd", "vsd_recall", 1.0)):  # VSD: vispy vs. ray casting
        assert abs(ours["mean"][key] - bop[err]["all"]) <= tol, (err, ours["mean"], bop[err])
        for name, row in ours["per_object"].items():
            assert abs(row[key] - bop[err][ids[name]]) <= tol, (err, name, row, bop[err])
