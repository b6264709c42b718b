"""refer: expressions verified against scenes with known answers, and the REFER/OCID files
read back by a minimal REFER-style reader of our own."""

from __future__ import annotations

import json
import os
import pickle
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from datagen.cli import app
from datagen.jobs.validate import validate
from datagen.refer.expressions import Obj, Query, colour_name, select, verified

runner = CliRunner()
UP = np.array([0.0, -1.0, 0.0])  # camera looking level: up is -y


def _obj(k: int, names: list[str], x: float, z: float, colour: str = "red",
         y: float = 0.0) -> Obj:
    """An object at camera-frame (x, y, z) metres, its mask centroid where it projects."""
    u = 0.5 + 615 * x / z / 640
    v = 0.5 + 615 * y / z / 480
    return Obj(k, names, (u, v), np.array([x, y, z]), colour, True)


def _kinds(o: Obj, objs: list[Obj]) -> dict[str, list[Query]]:
    out: dict[str, list[Query]] = {}
    for q in verified(o, objs, UP)[0]:
        out.setdefault(q.kind, []).append(q)
    return out


def test_mirroring_the_camera_flips_left_and_right():
    objs = [_obj(1, ["mallet"], -0.2, 0.7), _obj(2, ["spatula"], 0.0, 0.7),
            _obj(3, ["mallet"], 0.2, 0.7)]
    mirror = [replace(o, centroid=(1 - o.centroid[0], o.centroid[1]),
                      centre=o.centre * [-1, 1, 1]) for o in objs]
    for a, b in zip(objs, mirror, strict=True):
        qa = {(q.where, q.relation) for q in verified(a, objs, UP)[0]}
        qb = {(q.where, q.relation) for q in verified(b, mirror, UP)[0]}
        swap = {"left": "right", "right": "left"}
        assert qb == {(swap.get(w, w), swap.get(r, r)) for w, r in qa}
    assert ("left", None) in {(q.where, q.relation) for q in verified(objs[0], objs, UP)[0]}


def test_two_of_a_class_need_an_attribute_or_a_relation():
    objs = [_obj(1, ["mallet", "hammer"], -0.03, 0.7, "red"),
            _obj(2, ["mallet", "hammer"], 0.03, 0.72, "blue"),
            _obj(3, ["spatula"], 0.25, 0.7, "black")]
    for o in objs[:2]:
        kinds = _kinds(o, objs)
        assert "class" not in kinds  # "the mallet" would pick out two
        assert kinds["attribute"][0].colour == o.colour
        for qs in kinds.values():
            for q in qs:
                assert select(q, objs, UP) == [o.ann_id]
    assert "attribute" not in _kinds(objs[2], objs)  # its name alone is enough
    same = [replace(o, colour="red") for o in objs[:2]] + objs[2:]
    assert "attribute" not in _kinds(same[0], same)  # one colour: no attribute separates


def test_a_near_tie_gets_no_superlative_and_no_relation():
    near = [_obj(1, ["mallet"], -0.1, 0.60), _obj(2, ["mallet"], 0.1, 0.68)]
    assert not any(q.relation in ("closest", "farthest") for o in near
                   for q in verified(o, near, UP)[0])
    apart = [_obj(1, ["mallet"], -0.1, 0.60), _obj(2, ["mallet"], 0.1, 0.95)]
    rel = {q.relation for q in verified(apart[0], apart, UP)[0]}
    assert "closest" in rel
    # on the diagonal from the anchor: neither "left of" nor "in front of"
    diag = [_obj(1, ["mallet"], -0.1, 0.6), _obj(2, ["spatula"], 0.0, 0.7)]
    rel = {q.relation for q in verified(diag[0], diag, UP)[0]}
    assert not rel & {"left", "front", "right", "behind"}
    clear = [_obj(1, ["mallet"], -0.15, 0.7), _obj(2, ["spatula"], 0.0, 0.71)]
    assert "left" in {q.relation for q in verified(clear[0], clear, UP)[0]}


def test_colour_names_in_lab():
    assert colour_name(np.array([[210, 30, 30]] * 4)) == "red"
    assert colour_name(np.array([[30, 60, 190]] * 4)) == "blue"
    assert colour_name(np.array([[250, 250, 250], [235, 235, 235]])) == "white"
    # a red handle (55 % of the pixels) and a grey shaft: the mean is brown,
    # the dominant material is red
    screwdriver = np.array([[200, 25, 25]] * 55 + [[110, 110, 110]] * 45)
    assert colour_name(screwdriver) == "red"
    mean = screwdriver.mean(0, keepdims=True)
    assert colour_name(mean) != "red"  # what the old mean-of-the-mask rule said


# -- end to end ---------------------------------------------------------------------------------
def _read_refer(data_root: Path, dataset: str) -> dict:
    """A minimal REFER-style reader (as refer.py indexes): refs and instances from
    data_root/dataset, images from data_root/images/mscoco/images/train2014."""
    d = data_root / dataset
    refs = pickle.load(open(d / "refs(unc).p", "rb"))  # noqa: SIM115
    inst = json.loads((d / "instances.json").read_text())
    anns = {a["id"]: a for a in inst["annotations"]}
    imgs = {i["id"]: i for i in inst["images"]}
    cats = {c["id"]: c for c in inst["categories"]}
    sents = {}
    from pycocotools import mask as mu

    for r in refs:  # refer.py's getMask, as it is written
        ann, im = anns[r["ann_id"]], imgs[r["image_id"]]
        seg = ann["segmentation"]
        rle = mu.frPyObjects(seg, im["height"], im["width"]) if type(seg[0]) is list else seg
        m = np.sum(mu.decode(rle), axis=2)
        assert m.shape == (im["height"], im["width"]) and int(m.sum()) == ann["area"], r

        assert r["ann_id"] in anns and r["image_id"] in imgs and r["category_id"] in cats
        assert anns[r["ann_id"]]["image_id"] == r["image_id"]
        assert anns[r["ann_id"]]["category_id"] == r["category_id"]
        assert r["split"] in ("train", "val", "testA", "testB")
        for s in r["sentences"]:
            assert s["sent_id"] in r["sent_ids"] and s["tokens"] and s["raw"]
            sents[s["sent_id"]] = s
        path = data_root / "images/mscoco/images/train2014" / imgs[r["image_id"]]["file_name"]
        assert path.is_file(), path
    return {"refs": refs, "anns": anns, "sents": sents}


@pytest.fixture(scope="module")
def rendered(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("refer") / "render"
    r = runner.invoke(app, ["render", "--scenes", "4", "--views", "2", "--preset", "dr",
                            "--out", str(out), "--refer"])
    assert r.exit_code == 0, r.output
    return out


def test_render_refer_validates_and_every_ref_loads(rendered):
    assert validate(rendered).summary() == []
    got = _read_refer(rendered / "refer", "refcoco")
    man = json.loads((rendered / "refer/manifest.json").read_text())
    assert man["refs"] == len(got["refs"]) > 10
    assert {r["kind"] for r in got["refs"]} >= {"class", "location", "relation"}
    assert set(man["splits"]) == {"train", "val", "testA", "testB"}
    for r in got["refs"]:  # relations name a visible anchor of the same image
        for a in r["anchor_ann_ids"]:
            assert got["anns"][a]["image_id"] == r["image_id"]
            assert got["anns"][a]["visib_fract"] >= 0.3
        assert got["anns"][r["ann_id"]]["visib_fract"] >= 0.3
    parts = _read_refer(rendered / "refer" / "refcoco_parts", "refcoco")
    assert parts["refs"] and all(" of " in r["sentences"][0]["raw"] for r in parts["refs"])
    ocid = json.loads((rendered / "refer/ocid_style.json").read_text())
    assert len(ocid) == len(got["refs"])
    one = next(iter(ocid.values()))
    assert set(one) >= {"scene_path", "instance_id", "class", "sentence", "tokens", "bbox",
                        "sentence_type"}


def test_xyz_maps_agree_with_depth_and_k(rendered, tmp_path):
    r = runner.invoke(app, ["refer", str(rendered), "--xyz-png", "--overwrite", "--kinds",
                            "class"])
    assert r.exit_code == 0, r.output
    coco = json.loads((rendered / "coco/objects.json").read_text())
    im = coco["images"][0]
    xyz = np.load(rendered / "xyz" / f"{im['id']:06d}.npy")
    assert xyz.shape == (im["height"], im["width"], 3) and xyz.dtype == np.float32
    K = np.reshape(im["cam_K"], (3, 3))
    from pycocotools import mask as mu

    a = max((a for a in coco["annotations"] if a["image_id"] == im["id"]),
            key=lambda a: a["area"])
    m = mu.decode(a["segmentation"]).astype(bool)
    vs, us = np.nonzero(m)
    v, u = int(vs[len(vs) // 2]), int(us[len(us) // 2])
    z = xyz[v, u, 2]
    assert z > 0 and np.allclose(xyz[v, u, :2], [(u - K[0, 2]) * z / K[0, 0],
                                                  (v - K[1, 2]) * z / K[1, 1]], atol=1e-6)
    assert np.all(xyz[xyz[..., 2] == 0] == 0)
    import cv2

    q = cv2.imread(str(rendered / "xyz" / f"{im['id']:06d}.png"), cv2.IMREAD_UNCHANGED)
    q = q[..., ::-1].astype(float)  # x, y, z
    valid = xyz[..., 2] > 0
    assert np.array_equal(q[..., 2] > 0, valid)
    back = np.stack([lo + (q[..., c] - 1) / 65534 * (hi - lo) for c, (lo, hi) in
                     enumerate(((-2, 2), (-2, 2), (0, 4)))], -1)
    assert np.abs(back[valid] - xyz[valid]).max() < 4e-5
    # an object's T_cam_obj lies among the xyz points of its mask (within half the longest
    # shipped tool, 40 cm: the visible part of a tool cut by the image border is off centre)
    pts = xyz[m]
    assert np.linalg.norm(pts.mean(0) - np.asarray(a["T_cam_obj"])[:3, 3]) < 0.2
    man = json.loads((rendered / "refer/manifest.json").read_text())
    assert set(k for k, v in man["by_kind"].items() if v["written"]) == {"class"}


@pytest.mark.parametrize("args, message", [
    (["--kinds", "class,colour"], "--kinds: unknown colour"),
    (["--formats", "lavt"], "--formats: unknown lavt"),
])
def test_bad_refer_options_say_what_is_wrong(rendered, args, message):
    r = runner.invoke(app, ["refer", str(rendered), "--overwrite", *args])
    assert r.exit_code == 2 and message in r.output, r.output


def test_templates_are_checked(rendered, tmp_path):
    bad = tmp_path / "t.yaml"
    bad.write_text("class: ['the {nmae}']\n")
    r = runner.invoke(app, ["refer", str(rendered), "--overwrite", "--templates", str(bad)])
    assert r.exit_code == 2 and "unknown field" in r.output, r.output
    assert os.path.isdir(rendered / "refer")
