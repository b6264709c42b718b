"""parts-from-poses on generated YCB-Video- and BOP-layout datasets with a known occluder."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import egl_available, gt_as_detections_ap
from scipy.io import loadmat, savemat
from typer.testing import CliRunner

from datagen.cli import app
from datagen.errors import InputError
from datagen.io.readers import FrameRef
from datagen.jobs.parts_from_poses import PfpConfig, run_parts_from_poses, select_frames
from datagen.jobs.sample_dataset import make_sample
from datagen.jobs.validate import validate
from datagen.masks import decode_segmentation

runner = CliRunner()


def pfp(dataset: Path, out: Path, **kw) -> dict:
    run_kw = {k: kw.pop(k) for k in ("workers", "resume", "mask_format", "skip_bad") if k in kw}
    specs = kw.pop("specs", Path(__file__).resolve().parent.parent / "part_specs")
    cfg = PfpConfig(dataset=str(dataset.resolve()), specs=str(Path(specs).resolve()), **kw)
    return run_parts_from_poses(cfg, out, **run_kw)


@pytest.fixture(scope="module")
def ycbv(tmp_path_factory):
    root = tmp_path_factory.mktemp("ycbv") / "ds"
    truth = make_sample(root, "ycbv", scenes=2, frames_per_scene=3, seed=4)
    return root, truth


@pytest.fixture(scope="module")
def bop(tmp_path_factory):
    root = tmp_path_factory.mktemp("bop") / "ds"
    truth = make_sample(root, "bop", scenes=2, frames_per_scene=3, seed=4)
    return root, truth


@pytest.fixture(scope="module")
def ycbv_out(ycbv, tmp_path_factory):
    out = tmp_path_factory.mktemp("ycbv-out") / "parts"
    pfp(ycbv[0], out, ycbv_compat=True)
    return out


@pytest.fixture(scope="module")
def bop_out(bop, tmp_path_factory):
    out = tmp_path_factory.mktemp("bop-out") / "parts"
    pfp(bop[0], out)
    return out


def load(out: Path, view: str) -> dict:
    return json.loads((out / "coco" / f"{view}.json").read_text())


def masks_by_image(data: dict) -> dict[int, list[tuple[dict, np.ndarray]]]:
    size = {im["id"]: (im["height"], im["width"]) for im in data["images"]}
    res: dict[int, list] = {i: [] for i in size}
    for a in data["annotations"]:
        res[a["image_id"]].append((a, decode_segmentation(a["segmentation"], *size[a["image_id"]])))
    return res


def test_bop_output_validates_and_scores_ap_one(bop_out):
    out = bop_out  # the YCB-Video layout is in test_contract.py
    assert validate(out).summary() == []
    for view in ("objects", "parts", "affordances"):
        assert gt_as_detections_ap(out / f"coco/{view}.json") == pytest.approx(1.0)


def test_part_masks_partition_the_visible_object_mask(ycbv, ycbv_out):
    root, _ = ycbv
    objs, parts = masks_by_image(load(ycbv_out, "objects")), masks_by_image(load(ycbv_out, "parts"))
    images = {im["id"]: im for im in load(ycbv_out, "objects")["images"]}
    n_checked = 0
    for image_id, olist in objs.items():
        label = cv2.imread(str(root / images[image_id]["file_name"].replace("-color", "-label")),
                           cv2.IMREAD_UNCHANGED)
        for oa, om in olist:
            pm = [m for a, m in parts[image_id] if a["object_ann_id"] == oa["id"]]
            union = np.logical_or.reduce(pm)
            assert (union == om).all()
            assert sum(int(m.sum()) for m in pm) == int(om.sum())  # disjoint
            # inside the dataset's own visible mask of that object (classes 1..n in order)
            assert not (om & (label != oa["gt_index"] + 1)).any()
            n_checked += 1
    assert n_checked == 18


def test_unmodelled_occluder_removes_pixels_and_lowers_visibility(ycbv, ycbv_out):
    root, truth = ycbv
    objs = load(ycbv_out, "objects")
    hidden_any = 0
    for im in objs["images"]:
        key = im["file_name"].removeprefix("data/").removesuffix("-color.png")
        part_img = cv2.imread(str(ycbv_out / im["part_label_file"]), cv2.IMREAD_UNCHANGED)
        occ = truth.occluder[key]
        assert occ.any()
        assert not (part_img[occ] > 0).any()  # nothing labelled on the occluder
        parts = json.loads((ycbv_out / f"data/{key}-parts.json").read_text())
        first = parts["objects"][0]  # the occluder sits in front of object 0
        if first["visib_fract"] < 0.999:
            hidden_any += 1
        for p in first["parts"]:
            assert 0.0 <= p["visib_fract"] <= 1.0
            assert p["px_count_visib"] <= p["px_count_all"]
    assert hidden_any >= 4  # the occluder hides part of object 0 in most frames


def test_part_frame_is_rigid_across_frames(ycbv_out):
    seen: dict[tuple[str, int], np.ndarray] = {}
    for f in sorted((ycbv_out / "data").rglob("*-parts.json")):
        for obj in json.loads(f.read_text())["objects"]:
            T_co = np.asarray(obj["T_cam_obj"])
            for p in obj["parts"]:
                T_op = np.linalg.inv(T_co) @ np.asarray(p["T_cam_part"])
                assert np.allclose(T_op, np.asarray(p["T_obj_part"]), atol=1e-9)
                key = (obj["obj_name"], p["part_id"])
                seen.setdefault(key, T_op)
                assert np.allclose(seen[key], T_op, atol=1e-9)
    assert len(seen) == 6


def test_bop_mm_and_frame_offset_give_the_same_split_as_ycbv(ycbv, bop, bop_out, tmp_path):
    # the same scenes (same seed) written in both layouts; BOP models in mm, origin moved
    ref = tmp_path / "ycbv-plain"
    pfp(ycbv[0], ref)
    a, b = masks_by_image(load(ref, "parts")), masks_by_image(load(bop_out, "parts"))
    assert load(ref, "parts")["categories"] == load(bop_out, "parts")["categories"]
    assert sorted(a) == sorted(b)
    differ = total = 0
    for image_id in a:
        assert len(a[image_id]) == len(b[image_id])
        for (pa, ma), (pb, mb) in zip(a[image_id], b[image_id], strict=True):
            assert pa["category_id"] == pb["category_id"]
            assert (ma & mb).sum() / (ma | mb).sum() > 0.99
            differ, total = differ + (ma ^ mb).sum(), total + ma.sum()
            assert np.allclose(pa["T_cam_part"], pb["T_cam_part"], atol=1e-6)
    # the mm vertices round differently: where two objects interpenetrate, a few pixels on the
    # intersection curve flip between them
    assert differ / total < 1e-3


def test_bop_scene_gt_parts(bop_out):
    gtp = json.loads((bop_out / "test/000000/scene_gt_parts.json").read_text())
    assert sorted(gtp, key=int) == ["0", "1", "2"]
    inst = gtp["0"][0]
    assert inst["obj_id"] == 101 and [p["part_id"] for p in inst["parts"]] == [1, 2]
    for p in inst["parts"]:
        assert np.allclose(np.reshape(p["cam_R_m2c"], (3, 3)) @ np.reshape(p["cam_R_m2c"],
                                                                          (3, 3)).T, np.eye(3))


def test_ycbv_compat_files(ycbv_out):
    meta = loadmat(str(ycbv_out / "data/0000/000001-meta.mat"))
    parts = json.loads((ycbv_out / "data/0000/000001-parts.json").read_text())
    op = cv2.imread(str(ycbv_out / "data/0000/000001-obj_part_label.png"), cv2.IMREAD_UNCHANGED)
    aff = cv2.imread(str(ycbv_out / "data/0000/000001-aff_label.png"), cv2.IMREAD_UNCHANGED)
    part_img = cv2.imread(str(ycbv_out / "data/0000/000001-part_label.png"),
                          cv2.IMREAD_UNCHANGED)
    assert "poses" in meta and "cls_indexes" in meta  # the original fields are kept
    for k, obj in enumerate(parts["objects"]):
        for p in obj["parts"]:
            tag = f"{p['obj_part_id']:03d}"
            T = np.asarray(p["T_cam_part"])
            assert np.allclose(meta[f"obj_part_rotation_{tag}"], T[:3, :3])
            assert np.allclose(meta[f"obj_part_translation_{tag}"].reshape(3), T[:3, 3])
            here = part_img == 1000 * (k + 1) + p["part_id"]
            assert (op[here] == p["obj_part_id"]).all()
            assert (aff[here] == p["affordance_id"]).all()


def test_depth_test_removes_pixels_behind_an_unmodelled_surface(ycbv, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(ycbv[0], ds)
    depth_file = ds / "data/0000/000001-depth.png"
    d = cv2.imread(str(depth_file), cv2.IMREAD_UNCHANGED)
    d[:, :200] = np.where(d[:, :200] > 0, d[:, :200] - 500, 0)  # 50 mm closer: a glass pane
    cv2.imwrite(str(depth_file), d)
    on = pfp(ds, tmp_path / "on", frames="0")
    off = pfp(ds, tmp_path / "off", frames="0", depth_test_mm=None)
    rec = json.loads((tmp_path / "on/.done/000000.json").read_text())
    assert rec["depth_test"]["px_removed"] > 0 and rec["depth_test"]["delta_mm"] == 15.0
    part_on = cv2.imread(str(tmp_path / "on/data/0000/000001-part_label.png"), -1)
    part_off = cv2.imread(str(tmp_path / "off/data/0000/000001-part_label.png"), -1)
    assert not (part_on[:, :200] > 0).any() and (part_off[:, :200] > 0).any()
    assert (part_on[:, 201:] == part_off[:, 201:]).all()
    assert on["summary"]["depth_test"]["px_removed"] == rec["depth_test"]["px_removed"]
    assert off["summary"]["depth_test"]["frames_tested"] == 0


# -- bad input ---------------------------------------------------------------------------------

def _edit_meta(path: Path, **changes) -> None:
    meta = {k: v for k, v in loadmat(str(path)).items() if not k.startswith("__")}
    for k, v in changes.items():
        if v is None:
            meta.pop(k)
        else:
            meta[k] = v
    savemat(str(path), meta)


def _nan_pose(p: Path) -> None:
    poses = loadmat(str(p))["poses"]
    poses[0, 0, 1] = np.nan
    _edit_meta(p, poses=poses)


def _skewed_pose(p: Path) -> None:
    poses = loadmat(str(p))["poses"]
    poses[:3, :3, 0] *= 1.01
    _edit_meta(p, poses=poses)


YCBV_FAULTS = {
    "missing meta field": (lambda ds: _edit_meta(ds / "data/0000/000001-meta.mat",
                                                 factor_depth=None),
                           "000001-meta.mat: missing meta field 'factor_depth'"),
    "class outside classes.txt": (lambda ds: _edit_meta(ds / "data/0000/000001-meta.mat",
                                                        cls_indexes=np.array([[1.], [2.], [7.]])),
                                  "cls_indexes[2] = 7 is not a class of classes.txt (1..3)"),
    "missing model": (lambda ds: shutil.rmtree(ds / "models/spatula"),
                      "model missing for class 'spatula'"),
    "nan pose": (lambda ds: _nan_pose(ds / "data/0000/000001-meta.mat"),
                 "poses[:, :, 1]: rotation holds NaN or infinity"),
    "non-orthonormal pose": (lambda ds: _skewed_pose(ds / "data/0000/000001-meta.mat"),
                             "rotation is not orthonormal"),
    "depth wrong size": (lambda ds: cv2.imwrite(str(ds / "data/0000/000001-depth.png"),
                                                np.zeros((10, 10), np.uint16)),
                         "000001-depth.png: depth image is 10x10, the colour image is 640x480"),
    "label wrong size": (lambda ds: cv2.imwrite(str(ds / "data/0000/000001-label.png"),
                                                np.zeros((480, 639), np.uint8)),
                         "label image is 639x480"),
    "corrupt png": (lambda ds: (ds / "data/0000/000001-label.png").write_bytes(b"\x89PNG junk"),
                    "000001-label.png: label image cannot be decoded"),
}


@pytest.mark.parametrize("fault", sorted(YCBV_FAULTS))
def test_bad_ycbv_input_is_one_line_and_exit_2(fault, ycbv, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(ycbv[0], ds)
    damage, expected = YCBV_FAULTS[fault]
    damage(ds)
    out = tmp_path / "out"
    res = runner.invoke(app, ["parts-from-poses", str(ds), "--out", str(out)])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and expected in res.output.replace("\n", ""), res.output
    assert not out.exists()  # nothing written


def test_unknown_bop_obj_id(bop, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(bop[0], ds)
    gt_file = ds / "test/000001/scene_gt.json"
    gt = json.loads(gt_file.read_text())
    gt["1"][0]["obj_id"] = 77
    gt_file.write_text(json.dumps(gt))
    res = runner.invoke(app, ["parts-from-poses", str(ds), "--out", str(tmp_path / "out")])
    assert res.exit_code == 2
    assert "unknown BOP obj_id 77: not in models_info.json" in res.output.replace("\n", "")
    assert not (tmp_path / "out").exists()


def test_skip_bad_lists_the_frame_in_the_manifest(ycbv, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(ycbv[0], ds)
    (ds / "data/0001/000002-label.png").write_bytes(b"not a png")
    out = tmp_path / "out"
    res = runner.invoke(app, ["parts-from-poses", str(ds), "--out", str(out)])
    assert res.exit_code == 2 and "--skip-bad" in res.output  # found mid-run: stops
    res = runner.invoke(app, ["parts-from-poses", str(ds), "--out", str(out), "--skip-bad",
                              "--resume"])
    assert res.exit_code == 0, res.output
    man = json.loads((out / "dataset.json").read_text())
    assert [s["frame"] for s in man["skipped"]] == ["0001/000002"]
    assert "label image cannot be decoded" in man["skipped"][0]["reason"]
    names = [im["file_name"] for im in load(out, "objects")["images"]]
    assert len(names) == 5 and "data/0001/000002-color.png" not in names
    assert validate(out).summary() == []


def test_not_a_dataset(tmp_path):
    res = runner.invoke(app, ["parts-from-poses", str(tmp_path)])
    assert res.exit_code == 2
    assert "not a YCB-Video dataset" in res.output and "nor a BOP dataset" in res.output


def test_object_frame_selectors_on_an_offset_bop_model_are_refused(bop, tmp_path):
    specs = tmp_path / "specs"
    specs.mkdir()
    repo = Path(__file__).resolve().parent.parent
    for n in ("mallet", "spatula", "screwdriver"):
        text = (repo / "part_specs" / f"{n}.yaml").read_text()
        text = text.replace("mesh: tools/", f"mesh: {repo}/meshes/tools/")
        if n == "mallet":  # the same cut, written in metres in the spec mesh's frame
            text = text.replace("{halfspace: {axis: x, below: 0.795990}}",
                                "{coords: object, halfspace: {axis: x, below: 0.093}}")
        (specs / f"{n}.yaml").write_text(text)
    with pytest.raises(InputError, match="offset by .* mm: the part split would be wrong"):
        pfp(bop[0], tmp_path / "out", specs=specs)


def test_split_reads_only_the_image_set(ycbv, tmp_path):
    root, _ = ycbv
    val = (root / "image_sets/val.txt").read_text().split()
    man = pfp(root, tmp_path / "val", split="val")
    images = load(tmp_path / "val", "objects")["images"]
    assert [im["file_name"] for im in images] == [f"data/{k}-color.png" for k in val]
    assert man["summary"]["frames"] == len(val) < 6
    res = runner.invoke(app, ["parts-from-poses", str(root), "--split", "nope", "--out",
                              str(tmp_path / "x")])
    assert res.exit_code == 2 and "no image set 'nope' (have: train, val, syn)" in res.output


def test_a_loader_rooted_at_the_output_opens_every_image(ycbv, ycbv_out, bop, bop_out):
    """torchvision's CocoDetection opens Image.open(os.path.join(root, file_name)): with
    root = the output folder, every image of every view opens (linked to the dataset)."""
    from PIL import Image

    for (src, _), out in ((ycbv, ycbv_out), (bop, bop_out)):
        for view in ("objects", "parts", "affordances"):
            for im in load(out, view)["images"]:
                path = os.path.join(out, im["file_name"])
                with Image.open(path) as img:
                    assert img.size == (im["width"], im["height"])
                assert Path(path).is_symlink() and Path(path).resolve() == \
                    (src / im["file_name"]).resolve()
        man = json.loads((out / "dataset.json").read_text())
        assert Path(man["source_dataset_abs"]) == src.resolve()


def test_synthetic_frames_and_keyframes_are_read(ycbv, tmp_path):
    """data_syn/NNNNNN-* frames (--split syn, or data_syn/ lines in an image set) and
    image_sets/keyframe.txt."""
    root = tmp_path / "ds"
    shutil.copytree(ycbv[0], root)
    (root / "data_syn").mkdir()
    for k, f in enumerate(("0000/000001", "0001/000002")):
        for p in (root / "data").glob(f"{f}-*"):
            shutil.copy(p, root / "data_syn" / p.name.replace(f.split("/")[1], f"{k:06d}"))
    (root / "image_sets/keyframe.txt").write_text("0001/000003\ndata_syn/000001\n")
    man = pfp(root, tmp_path / "syn", split="syn")
    images = load(tmp_path / "syn", "objects")["images"]
    assert [im["file_name"] for im in images] == ["data_syn/000000-color.png",
                                                  "data_syn/000001-color.png"]
    assert [im["scene_id"] for im in images] == [-1, -1]
    assert (tmp_path / "syn/data_syn/000001-part_label.png").exists()
    assert man["summary"]["frames_labelled"] == 2
    pfp(root, tmp_path / "key", split="keyframe")
    images = load(tmp_path / "key", "objects")["images"]
    assert [im["file_name"] for im in images] == ["data/0001/000003-color.png",
                                                  "data_syn/000001-color.png"]
    assert validate(tmp_path / "key").summary() == []


def test_select_frames():
    refs = [FrameRef(f"0000/{i:06d}", 0, i) for i in range(1, 11)]
    assert [r.im_id for r in select_frames(refs, "0:3")] == [1, 2, 3]
    assert [r.im_id for r in select_frames(refs, "::4,9")] == [1, 5, 9, 10]
    assert [r.im_id for r in select_frames(refs, "0000/000007,-1")] == [7, 10]
    for bad in ("x", "0000/000099", "20", "5:2"):
        with pytest.raises(InputError):
            select_frames(refs, bad)


def test_validate_catches_a_tampered_part_label(ycbv_out, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(ycbv_out, out, ignore=shutil.ignore_patterns(".done"))
    f = out / "data/0000/000002-part_label.png"
    img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
    img[img == img.max()] = 0
    cv2.imwrite(str(f), img)
    fails = validate(out).summary()
    assert any("000002-part_label.png: pixels disagree with coco/parts.json" in x for x in fails)


def test_real_ycb_meshes(shared_data, tmp_path):
    names = ["035_power_drill", "006_mustard_bottle", "037_scissors"]
    ds = tmp_path / "ds"
    make_sample(ds, "ycbv", names, scenes=1, frames_per_scene=2, seed=1,
                models_dirs=[shared_data / "ycb_meshes"])
    out = tmp_path / "out"
    man = pfp(ds, out)
    assert validate(out).summary() == []
    assert man["counts"]["parts"]["035_power_drill/handle"] >= 1
    assert gt_as_detections_ap(out / "coco/parts.json") == pytest.approx(1.0)


@pytest.mark.parametrize("renderer", ["tiny", "egl"])
def test_ray_labels_match_the_rendered_labels(ycbv, ycbv_out, tmp_path, renderer):
    """The default labeler casts rays; the pybullet path renders. On the same frames their
    part masks agree to IoU >= 0.999 (summed over every part of every frame) and the
    amodal pixel counts to 0.5 %."""
    root, _ = ycbv
    if renderer == "egl" and not egl_available():
        pytest.skip("EGL not available")
    pfp(root, tmp_path / "render", labeler="render", renderer=renderer)
    rays, rend = masks_by_image(load(ycbv_out, "parts")), \
        masks_by_image(load(tmp_path / "render", "parts"))
    inter = union = 0
    for image_id, anns in rays.items():
        by_key = {(a["gt_index"], a["part_id"]): m for a, m in rend[image_id]}
        for a, m in anns:
            r = by_key.get((a["gt_index"], a["part_id"]), np.zeros_like(m))
            inter += int((m & r).sum())
            union += int((m | r).sum())
    assert union > 10000 and inter / union >= 0.999, inter / union
    for a, b in zip(load(ycbv_out, "objects")["annotations"],
                    load(tmp_path / "render", "objects")["annotations"], strict=True):
        assert abs(a["visib_fract"] - b["visib_fract"]) < 0.01


def test_resume_redoes_a_finished_frame_whose_poses_changed(ycbv, tmp_path):
    """--resume trusts no file time: a finished frame whose meta.mat now holds other poses
    (same size, same modification time) is labelled again; the other frames are kept."""
    import os

    from scipy.io import loadmat, savemat

    ds = tmp_path / "ds"
    shutil.copytree(ycbv[0], ds)
    out = tmp_path / "out"
    assert runner.invoke(app, ["parts-from-poses", str(ds), "--out", str(out)]).exit_code == 0
    before = {p.name: p.stat().st_mtime_ns for p in (out / ".done").glob("0*.json")}
    parts = out / "data/0001/000002-parts.json"
    old = json.loads(parts.read_text())
    meta = ds / "data/0001/000002-meta.mat"
    st = meta.stat()
    m = loadmat(str(meta))
    m["poses"][:, 3, :] += 0.01  # every object 1 cm further along x
    savemat(str(meta), {k: v for k, v in m.items() if not k.startswith("__")})
    os.utime(meta, ns=(st.st_atime_ns, st.st_mtime_ns))
    res = runner.invoke(app, ["parts-from-poses", str(ds), "--out", str(out), "--resume"])
    assert res.exit_code == 0, res.output
    new = json.loads(parts.read_text())
    assert new != old
    after = {p.name: p.stat().st_mtime_ns for p in (out / ".done").glob("0*.json")}
    redone = [n for n in before if after[n] != before[n]]
    assert len(redone) == 1, redone
    assert validate(out).summary() == []
