"""eval poses / eval masks / filter: the metrics on hand-computed cases, against independent
implementations (pycocotools, py_sod_metrics where installed), and end to end on a demo
output with known perturbations."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.io import savemat
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from datagen.cli import app
from datagen.eval import metrics
from datagen.eval.masks import instance_ious, weighted_fmeasure
from datagen.eval.template_filter import match

runner = CliRunner()


# -- metrics by hand ---------------------------------------------------------------------------
def test_vocap_auc_and_below_on_hand_computed_cases():
    assert metrics.vocap([0.0, 0.0, 0.0]) == pytest.approx(1.0)  # identity: AUC 100
    # sorted [0.01, 0.03, inf], accuracy [1/3, 2/3, 1]: 0.01/3 + 0.02*2/3 + 0.07*2/3, x 10
    assert metrics.vocap([0.03, np.inf, 0.01]) == pytest.approx(0.6333333, abs=1e-6)
    assert metrics.vocap([0.2, 0.5]) == 0.0  # all beyond 10 cm are infinite
    assert metrics.below([0.01, 0.03, np.inf]) == pytest.approx(1 / 3)
    # one error of d: the toolbox's step integration gives the whole area (a quirk it has)
    assert metrics.vocap([0.05]) == pytest.approx(1.0)


def test_add_is_the_translation_and_adds_forgives_a_symmetry():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(500, 3)) * 0.05
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=1).as_matrix()
    T2 = T.copy()
    T2[:3, 3] += [0.003, -0.004, 0.0]  # 5 mm
    assert metrics.add(pts, T, T2) == pytest.approx(0.005)
    assert metrics.add(pts, T, T) == 0.0
    ring = np.stack([np.cos(np.linspace(0, 2 * np.pi, 720, endpoint=False)),
                     np.sin(np.linspace(0, 2 * np.pi, 720, endpoint=False)),
                     np.zeros(720)], 1) * 0.04
    spin = np.eye(4)
    spin[:3, :3] = Rotation.from_euler("z", 33, degrees=True).as_matrix()
    assert metrics.adds(ring, T, T @ spin) < 1e-4 < 0.01 < metrics.add(ring, T, T @ spin)
    syms = metrics.symmetries("continuous", [], (0, 0, 1), (0, 0, 0), steps=360)
    assert metrics.mssd(ring, T, T @ spin, syms) < 1e-3


# -- eval poses end to end ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("eval") / "demo"
    r = runner.invoke(app, ["demo", "--out", str(out), "--images", "3"])
    assert r.exit_code == 0, r.output
    return out


def _preds(demo: Path, shift=(0.0, 0.0, 0.0), drop_every: int = 0) -> list[dict]:
    coco = json.loads((demo / "coco/objects.json").read_text())
    out = []
    for k, a in enumerate(coco["annotations"]):
        if drop_every and k % drop_every == 0:
            continue
        T = np.asarray(a["T_cam_obj"])
        T[:3, 3] += shift
        out.append({"image_id": a["image_id"], "object": a["category_id"], "T_cam": T.tolist(),
                    "score": 0.9})
    return out


def _eval(tmp_path: Path, demo: Path, preds: list[dict] | Path, *args: str) -> dict:
    p = preds if isinstance(preds, Path) else tmp_path / "pred.json"
    if not isinstance(preds, Path):
        p.write_text(json.dumps(preds))
    rep = tmp_path / "report.json"
    r = runner.invoke(app, ["eval", "poses", str(demo), str(p), "--out", str(rep), *args])
    assert r.exit_code == 0, r.output
    assert "| **mean** |" in r.output
    return json.loads(rep.read_text())["poses"]


def test_exact_predictions_score_zero_error_and_full_auc(demo, tmp_path):
    rep = _eval(tmp_path, demo, _preds(demo), "--parts", "--bop")
    for r in [*rep["per_object"].values(), *rep["per_part"].values()]:
        assert r["add_mean_mm"] == pytest.approx(0, abs=1e-6) and r["add_auc"] == 100
        assert r["missed"] == 0 and r["adds_lt2cm"] == 100
    assert rep["mean"]["mssd_recall"] == 100 and rep["mean"]["mspd_recall"] == 100
    assert rep["mean"]["vsd_recall"] == 100 and rep["mean"]["bop_ar"] == 100


def test_vsd_on_hand_made_depth_maps():
    gt = np.zeros((10, 10))
    gt[2:6, 2:6] = 0.5
    test = gt.copy()
    assert np.all(metrics.vsd(gt, gt, test, 0.1) == 0)
    far = np.zeros_like(gt)
    far[6:9, 6:9] = 0.5  # no overlap: every visible pixel is in the complement
    assert np.all(metrics.vsd(far, gt, test, 0.1) == 1)
    off = np.where(gt > 0, gt + 0.012, 0.0)  # 12 mm behind: visible, misaligned by 12 mm
    e = metrics.vsd(off, gt, test, 0.1)  # diameter 10 cm: tau = 5 mm .. 50 mm
    assert np.all(e[metrics.BOP_VSD_TAU * 0.1 <= 0.012] == 1)
    assert np.all(e[metrics.BOP_VSD_TAU * 0.1 > 0.012] == 0)
    occluder = test.copy()
    occluder[2:6, 2:4] = 0.3  # half the object hidden: those pixels count for neither
    assert np.all(metrics.vsd(gt, gt, occluder, 0.1) == 0)
    r = metrics.DepthRenderer(np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0.0]]) * 0.05,
                              np.array([[0, 1, 2]]))
    T = np.eye(4)
    T[2, 3] = 0.5
    K = np.array([[500.0, 0, 50], [0, 500, 50], [0, 0, 1]])
    box = r.window(T, K, 100, 100)
    d = r.depth(T, K, box)
    assert box[2] - box[0] > 40 and np.allclose(d[d > 0], 0.5, atol=1e-6)


def test_a_known_shift_gives_add_of_that_shift_and_misses_count(demo, tmp_path):
    rep = _eval(tmp_path, demo, _preds(demo, shift=(0.006, 0.0, -0.008)), "--parts")
    for r in [*rep["per_object"].values(), *rep["per_part"].values()]:
        assert r["add_mean_mm"] == pytest.approx(10.0, abs=1e-6)
        assert r["adds_mean_mm"] <= 10.0 + 1e-6
        assert r["add_lt2cm"] == 100
    rep = _eval(tmp_path, demo, _preds(demo, shift=(0.03, 0, 0), drop_every=2))
    n = sum(r["n"] for r in rep["per_object"].values())
    assert sum(r["missed"] for r in rep["per_object"].values()) == (n + 1) // 2
    assert all(r["add_lt2cm"] == 0 for r in rep["per_object"].values())


def test_bop_csv_and_json_agree_and_part_predictions_are_scored_on_their_own(demo, tmp_path):
    coco = json.loads((demo / "coco/objects.json").read_text())
    ims = {im["id"]: im for im in coco["images"]}
    preds = _preds(demo, shift=(0.004, 0.002, 0.0))
    lines = ["scene_id,im_id,obj_id,score,R,t,time"]
    for p in preds:
        T = np.asarray(p["T_cam"])
        im = ims[p["image_id"]]
        lines.append(f"{im['scene_id']},{im['im_id']},{p['object']},0.9,"
                     f"{' '.join(f'{v:.17g}' for v in T[:3, :3].ravel())},"
                     f"{' '.join(f'{v * 1000:.17g}' for v in T[:3, 3])},-1")
    csv = tmp_path / "pred.csv"
    csv.write_text("\n".join(lines) + "\n")
    a, b = _eval(tmp_path, demo, preds), _eval(tmp_path, demo, csv)
    assert a["per_object"] == b["per_object"]
    # parts predicted on their own: COCO parts.json's T_cam_part is the truth of each part
    parts = json.loads((demo / "coco/parts.json").read_text())
    cats = {c["id"]: c for c in parts["categories"]}
    own = [{"image_id": a["image_id"], "object": cats[a["category_id"]]["object_id"],
            "part_id": a["part_id"], "T_cam": a["T_cam_part"]} for a in parts["annotations"]]
    rep = _eval(tmp_path, demo, own, "--parts")
    assert all(r["missed"] == r["n"] for r in rep["per_object"].values())  # no object poses
    seen = {f"{cats[a['category_id']]['name']}" for a in parts["annotations"]}
    for name in seen:
        assert rep["per_part"][name]["add_mean_mm"] == pytest.approx(0, abs=1e-6), name


def test_ycbv_results_mats_and_the_symmetric_lists(tmp_path):
    ds = tmp_path / "ycbv"
    r = runner.invoke(app, ["sample-dataset", str(ds), "--scenes", "1", "--frames", "2"])
    assert r.exit_code == 0, r.output
    from scipy.io import loadmat

    res = tmp_path / "results"
    for k, meta in enumerate(sorted((ds / "data").glob("*/*-meta.mat"))):
        m = loadmat(str(meta))
        poses = []
        for j in range(m["poses"].shape[2]):
            P = m["poses"][:, :, j]
            x, y, z, w = Rotation.from_matrix(P[:, :3]).as_quat()
            poses.append([w, x, y, z, *P[:, 3]])
        rois = np.zeros((len(poses), 6))
        rois[:, 1] = np.asarray(m["cls_indexes"]).ravel()
        res.mkdir(exist_ok=True)
        savemat(str(res / f"{k:06d}.mat"), {"poses": np.array(poses), "rois": rois})
    rep = _eval(tmp_path, ds, res, "--symmetric", "densefusion")
    assert rep["frames"] == 2 and rep["symmetric"][0] == "024_bowl"
    for r in rep["per_object"].values():
        assert r["add_mean_mm"] == pytest.approx(0, abs=1e-4) and r["missed"] == 0


@pytest.mark.parametrize("pred, message", [
    ([{"image_id": 1, "object": "no_such_thing", "T_cam": np.eye(4).tolist()}],
     "is not an object of the ground truth"),
    ([{"image_id": 999, "object": 101, "T_cam": np.eye(4).tolist()}], "is not a COCO image"),
    ([{"image_id": 1, "object": 101, "T_cam": (np.eye(4) * 2).tolist()}], "prediction 0"),
    ({"not": "a list"}, "expected a JSON list"),
])
def test_bad_predictions_are_refused_with_one_line(demo, tmp_path, pred, message):
    p = tmp_path / "pred.json"
    p.write_text(json.dumps(pred))
    r = runner.invoke(app, ["eval", "poses", str(demo), str(p)])
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and message in lines[0], r.output


# -- masks ------------------------------------------------------------------------------------
def test_eval_masks_on_exact_and_empty_predictions(demo, tmp_path):
    coco = json.loads((demo / "coco/affordances.json").read_text())
    res = [{"image_id": a["image_id"], "category_id": a["category_id"],
            "segmentation": a["segmentation"], "score": 0.9} for a in coco["annotations"]]
    p = tmp_path / "res.json"
    p.write_text(json.dumps(res))
    r = runner.invoke(app, ["eval", "masks", str(demo), str(p), "--view", "affordances",
                            "--out", str(tmp_path / "rep.json")])
    assert r.exit_code == 0, r.output
    m = json.loads((tmp_path / "rep.json").read_text())["masks"]
    assert m["semantic"]["mean_wfb"] == pytest.approx(1.0, abs=1e-9)
    assert m["semantic"]["miou"] == 1.0 and m["semantic"]["pixel_accuracy"] == 1.0
    assert m["instance"]["ap"] == 1.0 and m["instance"]["miou"] == 1.0
    p.write_text(json.dumps([{**x, "score": 0.1} for x in res]))  # all below the threshold
    r = runner.invoke(app, ["eval", "masks", str(demo), str(p), "--view", "affordances",
                            "--out", str(tmp_path / "rep.json")])
    m = json.loads((tmp_path / "rep.json").read_text())["masks"]
    assert m["semantic"]["mean_wfb"] == 0.0 and m["instance"]["miou"] == 0.0
    assert m["instance"]["ap"] == 1.0  # AP ranks by score: all of them are still there


def _blob_pairs(n: int = 8) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(3)
    out = []
    for k in range(n):
        gt = np.zeros((96, 128), np.uint8)
        cv2.ellipse(gt, (64, 48), (int(rng.integers(12, 40)), int(rng.integers(8, 30))),
                    float(rng.uniform(0, 180)), 0, 360, 1, -1)
        pred = np.roll(gt, (int(rng.integers(-6, 7)), int(rng.integers(-6, 7))), (0, 1))
        if k % 3 == 0:
            pred = cv2.dilate(pred, np.ones((5, 5), np.uint8))
        out.append((gt.astype(bool), pred.astype(float)))
    return out


def test_weighted_fmeasure_against_py_sod_metrics(tmp_path):
    """py_sod_metrics is not a dependency: imported when installed, else run by the Python
    named in DATAGEN_SOD_PYTHON, else skipped."""
    pairs = _blob_pairs()
    ours = [weighted_fmeasure(p, g) for g, p in pairs]
    assert ours[0] < 1.0 and all(0 <= v <= 1 for v in ours)
    script = ("import sys, numpy as np, py_sod_metrics\n"
              "d = np.load(sys.argv[1])\n"
              "for k in range(len(d.files) // 2):\n"
              "    w = py_sod_metrics.WeightedFmeasure()\n"
              "    w.step(pred=d[f'p{k}'], gt=d[f'g{k}'])\n"
              "    print(repr(float(w.get_results()['wfm'])))\n")
    arrays = {}
    for k, (g, p) in enumerate(pairs):
        arrays[f"g{k}"] = g.astype(np.uint8) * 255
        arrays[f"p{k}"] = (p * 255).astype(np.uint8)
    np.savez(tmp_path / "pairs.npz", **arrays)
    (tmp_path / "sod.py").write_text(script)
    try:
        import py_sod_metrics  # noqa: F401

        python = None
    except ImportError:
        python = os.environ.get("DATAGEN_SOD_PYTHON")
        if not python:
            pytest.skip("py_sod_metrics is not installed (set DATAGEN_SOD_PYTHON to a Python "
                        "that has it)")
    import sys

    r = subprocess.run([python or sys.executable, str(tmp_path / "sod.py"),
                        str(tmp_path / "pairs.npz")], capture_output=True, text=True,
                       check=True)
    theirs = [float(v) for v in r.stdout.split()]
    assert np.allclose(ours, theirs, atol=1e-9), (ours, theirs)


def test_instance_ious_match_by_hungarian_and_count_misses():
    a = np.zeros((20, 20), bool)
    a[2:8, 2:8] = True
    b = np.zeros((20, 20), bool)
    b[10:18, 10:18] = True
    assert instance_ious([a, b], [b, a]) == [1.0, 1.0]
    assert instance_ious([a, b], [a]) == [1.0, 0.0]
    assert instance_ious([a], []) == [0.0]


# -- filter -----------------------------------------------------------------------------------
def _shape(kind: str) -> np.ndarray:
    m = np.zeros((90, 90), np.uint8)
    if kind == "L":
        cv2.rectangle(m, (10, 10), (28, 80), 1, -1)
        cv2.rectangle(m, (10, 62), (70, 80), 1, -1)
    else:  # T
        cv2.rectangle(m, (10, 10), (80, 26), 1, -1)
        cv2.rectangle(m, (37, 10), (53, 82), 1, -1)
    return m


def _placed(m: np.ndarray, angle: float, scale: float, at=(160, 120), flip=False) -> np.ndarray:
    m = np.fliplr(m) if flip else m
    big = np.zeros((240, 320), np.uint8)
    big[at[1] - 45:at[1] + 45, at[0] - 45:at[0] + 45] = m
    M = cv2.getRotationMatrix2D((float(at[0]), float(at[1])), angle, scale)
    return cv2.warpAffine(big, M, (320, 240), flags=cv2.INTER_NEAREST).astype(bool)


def test_template_match_recovers_turn_scale_and_mirror():
    L = _shape("L").astype(bool)
    for angle, scale, flip in [(0, 1.0, False), (37, 1.3, False), (-120, 0.8, True)]:
        r = match(_placed(_shape("L"), angle, scale, flip=flip), [L])
        assert r.iou > 0.93 and r.mirror == flip
        if not flip:
            assert abs((r.angle_deg - angle + 180) % 360 - 180) <= 2


def test_filter_keeps_whole_instances_and_drops_occluded_merged_and_spurious(tmp_path):
    from pycocotools import mask as mu

    tdir = tmp_path / "templates"
    (tdir / "001_l").mkdir(parents=True)
    (tdir / "002_t").mkdir()
    cv2.imwrite(str(tdir / "001_l/a_mask.png"), _shape("L") * 255)
    cv2.imwrite(str(tdir / "002_t/b_mask.png"), _shape("T") * 255)
    (tdir / "templates.json").write_text(json.dumps({"templates": [
        {"category_id": 1, "mask": "001_l/a_mask.png"},
        {"category_id": 2, "mask": "002_t/b_mask.png"}]}))
    whole = [(1, _placed(_shape("L"), 25, 1.2)), (2, _placed(_shape("T"), -70, 0.9)),
             (1, _placed(_shape("L"), 160, 1.0, flip=True))]
    occluded = _placed(_shape("T"), 10, 1.1)
    occluded[:, 165:] = False
    blob = np.zeros((240, 320), np.uint8)
    cv2.circle(blob, (150, 110), 35, 1, -1)
    merged = _placed(_shape("L"), 0, 1.0, at=(130, 120)) | _placed(_shape("L"), 180, 1.0,
                                                                    at=(175, 125))
    bad = [(2, occluded), (1, blob.astype(bool)), (1, merged)]
    preds = []
    for k, (cat, m) in enumerate(whole + bad):
        rle = mu.encode(np.asfortranarray(m.astype(np.uint8)))
        preds.append({"image_id": 1, "category_id": cat, "score": 0.9, "id": k,
                      "segmentation": {"size": rle["size"], "counts": rle["counts"].decode()}})
    preds.append({**preds[0], "id": 99, "score": 0.2})  # a whole one, but a low score
    p = tmp_path / "pred.json"
    p.write_text(json.dumps(preds))
    out = tmp_path / "kept.json"
    r = runner.invoke(app, ["filter", str(p), "--templates", str(tdir), "--out", str(out)])
    assert r.exit_code == 0, r.output
    kept = json.loads(out.read_text())
    assert sorted(a["id"] for a in kept) == [0, 1, 2], [(a["id"], a["template_score"])
                                                         for a in kept]
    assert all(a["template_score"] > 0.9 for a in kept)
    rep = json.loads((tmp_path / "kept_report.json").read_text())
    fr = rep["kept_fraction_by_threshold"]
    assert list(fr["iou"].values()) == sorted(fr["iou"].values(), reverse=True)
    assert fr["iou"]["0.7"] == fr["distance"]["0.3"]  # the two readings, mirrored
    assert "1 - IoU <= eta_c" in r.output
    r = runner.invoke(app, ["filter", str(p), "--templates", str(tmp_path), "--out", str(out)])
    assert r.exit_code == 2 and "templates.json" in r.output


def test_filter_maps_renumbered_categories_and_refuses_an_ambiguous_id(tmp_path):
    """`templates` numbers categories 1..C and keeps the COCO file's id as `source_id`.
    With a COCO file's ids 2 (L) and 3 (T), the templates have 1 (L) and 2 (T): a prediction
    of 2 is the L in one numbering and the T in the other. It was compared with the T's
    templates and dropped (a whole L, exit 0); now it is refused unless --ids says which,
    and mapped by name where PRED is a COCO file with categories."""
    from pycocotools import mask as mu

    tdir = tmp_path / "templates"
    (tdir / "001_l").mkdir(parents=True)
    (tdir / "002_t").mkdir()
    cv2.imwrite(str(tdir / "001_l/a_mask.png"), _shape("L") * 255)
    cv2.imwrite(str(tdir / "002_t/b_mask.png"), _shape("T") * 255)
    (tdir / "templates.json").write_text(json.dumps({
        "categories": [{"id": 1, "name": "l", "source_id": 2},
                       {"id": 2, "name": "t", "source_id": 3}],
        "templates": [{"category_id": 1, "mask": "001_l/a_mask.png"},
                      {"category_id": 2, "mask": "002_t/b_mask.png"}]}))
    rle = mu.encode(np.asfortranarray(_placed(_shape("L"), 25, 1.2).astype(np.uint8)))
    seg = {"size": rle["size"], "counts": rle["counts"].decode()}
    out = tmp_path / "kept.json"

    def kept(cat: int, *args: str, coco: bool = False) -> int | str:
        ann = {"image_id": 1, "category_id": cat, "score": 0.9, "id": 0, "segmentation": seg}
        data = {"images": [{"id": 1, "width": 320, "height": 240}], "annotations": [ann],
                "categories": [{"id": 7, "name": "l"}, {"id": 8, "name": "t"}]} if coco \
            else [ann]
        (tmp_path / "p.json").write_text(json.dumps(data))
        r = runner.invoke(app, ["filter", str(tmp_path / "p.json"), "--templates", str(tdir),
                                "--out", str(out), *args])
        if r.exit_code:
            return r.output
        res = json.loads(out.read_text())
        return len(res["annotations"] if coco else res)

    assert "--ids source" in kept(2) and "2->1, 3->2" in kept(2)
    assert kept(2, "--ids", "source") == 1  # the COCO file's L
    assert kept(2, "--ids", "templates") == 0  # the templates' T: the L does not match it
    assert kept(1, "--ids", "templates") == 1
    assert kept(1) == 1 and kept(3) == 0  # only one numbering has 1 (the L) and 3 (the T)
    assert kept(7, coco=True) == 1 and kept(8, coco=True) == 0  # by name: l, t
    assert "--ids must be" in kept(2, "--ids", "both")
    man = json.loads((tdir / "templates.json").read_text())
    man["categories"][0]["source_id"] = True  # (a bool is no id: it had been read as 1)
    (tdir / "templates.json").write_text(json.dumps(man))
    assert "with integer ids" in kept(2)


BOP_SCRIPT = r'''
import json, sys
import numpy as np
from bop_toolkit_lib import inout, misc, pose_error
from bop_toolkit_lib.rendering import renderer_vispy
a = json.load(open(sys.argv[1]))
K = np.array(a["K"]); w, h = a["width"], a["height"]
model = inout.load_ply(a["ply"])
ren = renderer_vispy.RendererVispy(w, h, mode="depth")
ren.add_object(a["obj_id"], a["ply"])
depth = np.load(a["depth"]).astype(np.float64)  # mm
syms = misc.get_symmetry_transformations(a["info"], 0.01)
Rg, tg = np.array(a["Rg"]), np.array(a["tg"]).reshape(3, 1)
out = []
for Re, te in a["est"]:
    Re, te = np.array(Re), np.array(te).reshape(3, 1)
    vsd = pose_error.vsd(Re, te, Rg, tg, depth, K, 15, a["taus"], True, a["info"]["diameter"],
                         ren, a["obj_id"], "step")
    out.append({"vsd": [float(v) for v in vsd],
                "mssd": float(pose_error.mssd(Re, te, Rg, tg, model["pts"], syms)),
                "mspd": float(pose_error.mspd(Re, te, Rg, tg, K, model["pts"], syms))})
print(json.dumps(out))
'''


def test_bop_errors_against_bop_toolkit(demo, tmp_path):
    """VSD, MSSD and MSPD of ours against bop_toolkit's pose_error (its vispy renderer),
    run under the Python named by BOP_TOOLKIT_PYTHON; skipped where it is not installed."""
    import trimesh
    from helpers import consumer_python

    py = consumer_python("BOP_TOOLKIT_PYTHON", "bop_toolkit_lib.rendering.renderer_vispy")
    if py is None:
        pytest.skip("bop_toolkit is not installed (set BOP_TOOLKIT_PYTHON)")
    from datagen.refer.views import depth_of

    coco = json.loads((demo / "coco/objects.json").read_text())
    info = json.loads((demo / "models/models_info.json").read_text())
    im = coco["images"][0]
    a = max((a for a in coco["annotations"] if a["image_id"] == im["id"] and
             "symmetries_discrete" not in info[str(a["category_id"])] and
             "symmetries_continuous" not in info[str(a["category_id"])]),
            key=lambda a: a["area"])
    oid = a["category_id"]
    ply = demo / "models" / f"obj_{oid:06d}.ply"
    mesh = trimesh.load(ply, process=False)
    pts = np.asarray(mesh.vertices) / 1000
    K = np.reshape(im["cam_K"], (3, 3))
    depth = depth_of(demo, im)
    assert depth is not None
    Tg = np.asarray(a["T_cam_obj"])
    ests = []
    for shift, turn in [((0.004, 0, 0), 0), ((0, 0.002, 0.01), 4), ((0.02, -0.01, 0), 15)]:
        T = Tg.copy()
        T[:3, :3] = T[:3, :3] @ Rotation.from_euler("xz", [turn, turn / 2],
                                                    degrees=True).as_matrix()
        T[:3, 3] += shift
        ests.append(T)
    np.save(tmp_path / "depth.npy", depth * 1000)
    (tmp_path / "args.json").write_text(json.dumps({
        "K": K.tolist(), "width": im["width"], "height": im["height"], "ply": str(ply),
        "obj_id": oid, "depth": str(tmp_path / "depth.npy"), "info": info[str(oid)],
        "Rg": Tg[:3, :3].tolist(), "tg": (Tg[:3, 3] * 1000).tolist(),
        "taus": metrics.BOP_VSD_TAU.tolist(),
        "est": [[T[:3, :3].tolist(), (T[:3, 3] * 1000).tolist()] for T in ests]}))
    (tmp_path / "bop.py").write_text(BOP_SCRIPT)
    r = subprocess.run([py, str(tmp_path / "bop.py"), str(tmp_path / "args.json")],
                       capture_output=True, text=True, env={**os.environ,
                                                            "EGL_PLATFORM": "surfaceless"})
    assert r.returncode == 0, r.stderr[-2000:]
    theirs = json.loads(r.stdout.strip().splitlines()[-1])
    ren = metrics.DepthRenderer(pts, np.asarray(mesh.faces))
    diameter = info[str(oid)]["diameter"] / 1000
    for T, t in zip(ests, theirs, strict=True):
        box = (0, 0, im["width"], im["height"])
        ours_vsd = metrics.vsd(ren.depth(T, K, box), ren.depth(Tg, K, box), depth, diameter)
        assert np.allclose(ours_vsd, t["vsd"], atol=0.03), (ours_vsd, t["vsd"])
        assert metrics.mssd(pts, Tg, T, [np.eye(4)]) * 1000 == pytest.approx(t["mssd"],
                                                                            rel=1e-6)
        assert metrics.mspd(pts, Tg, T, [np.eye(4)], K) == pytest.approx(t["mspd"], rel=1e-6)
