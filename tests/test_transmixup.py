"""TransMixup on generated few-shot COCO sets (and on the real ClearGrasp set when present)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import gt_as_detections_ap, make_set
from pycocotools import mask as mask_util
from typer.testing import CliRunner

from datagen.cli import app
from datagen.jobs.transmixup import run_transmixup
from datagen.jobs.validate import validate
from datagen.masks import decode_segmentation
from datagen.transmixup.mix import MixConfig, affine, paste_one
from datagen.transmixup.source import load_coco

runner = CliRunner()


def mix(coco: Path, out: Path, seed: int = 0, workers: int = 1, **kw) -> dict:
    cfg = MixConfig(coco=str(coco), **{"num_images": 12, "shots": 3, **kw})
    return run_transmixup(cfg, out, seed, workers)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    coco = make_set(tmp_path_factory.mktemp("src"))
    out = tmp_path_factory.mktemp("mix") / "ds"
    mix(coco, out)
    return coco, out


def test_no_pixel_in_two_instances_and_areas_are_exact(small):
    _, out = small
    data = json.loads((out / "coco/objects.json").read_text())
    assert data["categories"][0]["id"] == 1 and "source_id" in data["categories"][0]
    assert min(a["id"] for a in data["annotations"]) == 1
    for im in data["images"]:
        owner = np.zeros((im["height"], im["width"]), np.int32)
        for a in data["annotations"]:
            if a["image_id"] != im["id"]:
                continue
            m = decode_segmentation(a["segmentation"], im["height"], im["width"])
            assert int(m.sum()) == a["area"] and m.shape == (im["height"], im["width"])
            assert not (owner[m] > 0).any()  # subtract mode: a partition
            owner[m] = a["id"]
            assert {"source_image_id", "source_ann_id", "alpha", "depth_order",
                    "occluded_fraction", "affine"} <= set(a)
    pasted = [a for a in data["annotations"] if a["depth_order"] > 0]
    assert pasted and all(0.5 <= a["alpha"] <= 0.75 for a in pasted)


def test_keep_mode_lets_masks_overlap(small, tmp_path):
    coco, _ = small
    mix(coco, tmp_path / "keep", occlusion="keep", num_images=8, max_pastes=5)
    data = json.loads((tmp_path / "keep/coco/objects.json").read_text())
    overlap = 0
    for im in data["images"]:
        total = np.zeros((im["height"], im["width"]), np.int32)
        for a in data["annotations"]:
            if a["image_id"] == im["id"]:
                total += decode_segmentation(a["segmentation"], im["height"], im["width"])
        overlap += int((total > 1).sum())
    assert overlap > 0


def test_alpha_one_identity_paste_reproduces_the_source_pixels(small):
    coco, _ = small
    src = load_coco(coco)
    im = src.images[10]
    img = cv2.imread(str(im.path))
    inst = im.instances[0]
    mask = inst.mask.full()
    x0, y0, x1, y1 = inst.mask.box
    from datagen.transmixup.mix import Paste

    p = Paste(inst, 10)
    p.cut(img)
    cfg = MixConfig(coco="x", rotate_deg=0, scale=(1, 1), shear_deg=0)
    A, cw, ch = affine(np.random.default_rng(0), cfg, x1 - x0, y1 - y0)
    target = np.zeros_like(img)
    label = paste_one(target, p, A, cw, ch, int(x0), int(y0), 1.0)
    assert (target[mask] == img[mask]).all()
    assert (target[~mask] == 0).all()
    assert (label.full() == mask).all()


@pytest.mark.parametrize("region", ["20,30,40,25", "image"])
def test_paste_centres_lie_in_the_region(small, tmp_path, region):
    coco, _ = small
    mix(coco, tmp_path / "out", seed=2, num_images=20, region=region, rotate_deg=0,
        shear_deg=0, scale=(0.6, 0.6))
    data = json.loads((tmp_path / "out/coco/objects.json").read_text())
    x0, y0, x1, y1 = (20, 30, 60, 55) if region != "image" else (0, 0, 160, 120)
    pasted = [a for a in data["annotations"] if a["depth_order"] > 0]
    assert len(pasted) > 10
    sources = {(a["image_id"], a["id"]): a for a in
               json.loads(coco.read_text())["annotations"]}
    for a in pasted:
        src = sources[(a["source_image_id"], a["source_ann_id"])]
        m = decode_segmentation(src["segmentation"], 120, 160)
        ys, xs = np.nonzero(m)
        w, h = xs.max() - xs.min() + 1, ys.max() - ys.min() + 1
        centre = np.asarray(a["affine"]) @ [(w - 1) / 2, (h - 1) / 2, 1.0]
        # the canvas is placed by rounding: its centre lies within a pixel of the draw
        assert x0 - 1 <= centre[0] <= x1 + 1 and y0 - 1 <= centre[1] <= y1 + 1, centre


def test_polygons_sparse_categories_and_crowd(tmp_path):
    coco = make_set(tmp_path / "src", polygons=True, cat_ids=(0, 7))
    data = json.loads(coco.read_text())
    data["annotations"][2]["iscrowd"] = 1  # crowd: carried over, never pasted
    data["images"].append({"id": 99, "file_name": "images/absent.png", "width": 160,
                           "height": 120})
    coco.write_text(json.dumps(data))
    man = mix(coco, tmp_path / "out")
    assert [c["source_id"] for c in man["categories"]] == [0, 7]
    assert man["input"]["images_missing"] == ["images/absent.png"]
    out = json.loads((tmp_path / "out/coco/objects.json").read_text())
    assert {c["id"] for c in out["categories"]} == {1, 2}
    pasted_from = {a["source_ann_id"] for a in out["annotations"] if a["depth_order"] > 0}
    assert data["annotations"][2]["id"] not in pasted_from
    assert validate(tmp_path / "out").summary() == []


def _list_counts(coco: Path) -> None:
    data = json.loads(coco.read_text())
    for a in data["annotations"]:
        rle = a["segmentation"]
        m = mask_util.decode({"size": rle["size"], "counts": rle["counts"].encode()})
        flat = m.reshape(-1, order="F")
        change = np.flatnonzero(np.diff(np.r_[0, flat, 0]))
        runs = np.diff(np.r_[0, change, flat.size])
        a["segmentation"] = {"size": rle["size"], "counts": [int(r) for r in runs[:-1]] +
                             ([int(runs[-1])] if runs[-1] else [])}
    coco.write_text(json.dumps(data))


def test_rle_with_list_counts(tmp_path):
    coco = make_set(tmp_path / "src")
    ref = load_coco(coco)
    _list_counts(coco)
    got = load_coco(coco)
    for iid, im in ref.images.items():
        for a, b in zip(im.instances, got.images[iid].instances, strict=True):
            assert (a.mask.full() == b.mask.full()).all()


def _edit(coco: Path, fn) -> None:  # noqa: ANN001
    data = json.loads(coco.read_text())
    fn(data)
    coco.write_text(json.dumps(data))


BAD = {
    "annotation on an unlisted image": (lambda d: d["annotations"][0].update(image_id=555),
                                        "annotation 100: image_id 555 is not in 'images'"),
    "mask larger than the image": (
        lambda d: d["annotations"][1].update(segmentation={"size": [240, 320],
                                                           "counts": "PP0"}),
        "annotation 101: RLE size [240, 320] differs from the image size [120, 160]"),
    "no segmentation": (lambda d: d["annotations"][2].pop("segmentation"),
                        "annotation 102: no usable segmentation"),
    "unknown category": (lambda d: d["annotations"][0].update(category_id=42),
                         "category_id 42 is not in 'categories'"),
    "short polygon": (lambda d: d["annotations"][0].update(segmentation=[[1, 2, 3, 4]]),
                      "polygon with fewer than 3 points"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_messy_coco_is_rejected_with_one_line(case, tmp_path):
    coco = make_set(tmp_path / "src")
    fn, message = BAD[case]
    _edit(coco, fn)
    out = tmp_path / "out"
    res = runner.invoke(app, ["transmixup", str(coco), "--shots", "3", "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert message in res.output.replace("\n", ""), res.output
    assert len([ln for ln in res.output.splitlines() if ln.startswith("error:")]) == 1
    assert not out.exists()


def test_no_isolated_instance_is_said_clearly(tmp_path):
    coco = make_set(tmp_path / "src", n_images=1)
    _edit(coco, lambda d: [a.update(iscrowd=1) for a in d["annotations"]])
    res = runner.invoke(app, ["transmixup", str(coco), "--out", str(tmp_path / "out")])
    assert res.exit_code == 2 and "no isolated instances" in res.output


def test_bad_arguments(tmp_path):
    coco = make_set(tmp_path / "src")
    for args, message in ((["--alpha", "0.9,0.5"], "min 0.9 > max 0.5"),
                          (["--region", "1,2,3"], "expected bin, image or x,y,w,h"),
                          (["--scale", "abc"], "expected two numbers")):
        res = runner.invoke(app, ["transmixup", str(coco), "--out", str(tmp_path / "o"),
                                  *args])
        assert res.exit_code == 2 and message in res.output.replace("\n", ""), res.output


def test_templates(small, tmp_path):
    coco, _ = small
    res = runner.invoke(app, ["templates", str(coco), "--shots", "3", "--out",
                              str(tmp_path / "t")])
    assert res.exit_code == 0, res.output
    man = json.loads((tmp_path / "t/templates.json").read_text())
    assert len(man["templates"]) >= 3
    t = man["templates"][0]
    rgba = cv2.imread(str(tmp_path / "t" / t["file"]), cv2.IMREAD_UNCHANGED)
    assert rgba.shape == (t["size"], t["size"], 4) and int((rgba[..., 3] > 0).sum()) == t["area"]


def test_real_cleargrasp_set(shared_data, tmp_path):
    coco = shared_data / "cleargrasp_coco" / "annotations.json"
    man = mix(coco, tmp_path / "cg", num_images=6, shots=3)
    assert man["sources"] >= 1  # 2 of its 11 bottles are isolated
    assert validate(tmp_path / "cg").summary() == []
    assert gt_as_detections_ap(tmp_path / "cg/coco/objects.json") == pytest.approx(1.0)
    shutil.rmtree(tmp_path / "cg")
