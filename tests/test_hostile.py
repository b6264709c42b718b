"""Hostile and broken inputs, one row each: what a careful user or an attacker would try.

Every row builds its inputs in its own folder, runs one command and checks the exit code,
the first `error:` line, that no file outside `--out` changed (the file system, not the
message) and that a failed run left no output folder behind. The rows of `TAMPER` break a
real output and expect `datagen validate` to report it (exit 1, no traceback).
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import make_set
from scipy.io import loadmat, savemat
from typer.testing import CliRunner

from datagen.cli import app
from datagen.jobs.render import run_render
from datagen.jobs.sample_dataset import make_sample
from datagen.scene.config import RenderConfig

runner = CliRunner()
EVIL = f"/tmp/datagen-evil-{uuid.uuid4().hex[:8]}"  # nothing may ever appear here


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("fixtures")
    make_set(root / "coco")
    make_sample(root / "ycbv", "ycbv", scenes=1, frames_per_scene=2, seed=1, renderer="tiny")
    make_sample(root / "bop", "bop", scenes=1, frames_per_scene=2, seed=1, renderer="tiny")
    run_render(RenderConfig(scenes=1, views=2, width=160, height=120,
                            image_format="png"), root / "render", seed=0)
    return {p.name: p for p in root.iterdir()}


@dataclass
class Row:
    """`setup(d, copy)` prepares inputs in folder d (`copy(name)` copies a fixture there)
    and returns the command line; `out` is d / "out" unless setup made it otherwise."""

    setup: Callable[[Path, Callable[[str], Path]], list[str]]
    code: int
    message: str  # expected in the first error line


# -- input editors ------------------------------------------------------------------------------
def coco_edit(path: Path, fn: Callable[[dict], object]) -> Path:
    data = json.loads(path.read_text())
    fn(data)
    path.write_text(json.dumps(data))
    return path


def meta_edit(path: Path, **fields: object) -> None:
    m = {k: v for k, v in loadmat(str(path)).items() if not k.startswith("__")}
    m.update(fields)
    savemat(str(path), m)


def yaml_cfg(d: Path, text: str) -> str:
    (d / "scene.yaml").write_text(text)
    return str(d / "scene.yaml")


def json_edit(path: Path, fn: Callable[[dict], object]) -> None:
    data = json.loads(path.read_text())
    fn(data)
    path.write_text(json.dumps(data))


def _coco(d: Path, c: Callable, fn: Callable[[dict], object], *extra: str) -> list[str]:
    src = c("coco")
    coco_edit(src / "annotations.json", fn)
    return ["transmixup", str(src / "annotations.json"), "--num-images", "2", "--out",
            str(d / "out"), *extra]


def _pfp(d: Path, c: Callable, which: str, edit: Callable[[Path], object],
         *extra: str) -> list[str]:
    ds = c(which)
    edit(ds)
    return ["parts-from-poses", str(ds), "--out", str(d / "out"), *extra]


def _render(d: Path, *args: str) -> list[str]:
    return ["render", "--out", str(d / "out"), "--scenes", "1", "--views", "1",
            "--resolution", "80x60", *args]


def _set(path: list, value: object) -> Callable[[dict], None]:
    """An editor setting data[path[0]][path[1]]... = value."""
    def fn(data: dict) -> None:
        x = data
        for k in path[:-1]:
            x = x[k]
        x[path[-1]] = value
    return fn


def _truncate(path: Path, size: int) -> None:
    data = path.read_bytes()
    path.unlink()  # (a link into the shared fixture is replaced, not written through)
    path.write_bytes(data[:size])


def _image_sets_escape(ds: Path) -> None:
    (ds.parent / "elsewhere/0001").mkdir(parents=True)
    for f in (ds / "data/0000").glob("000001-*"):
        shutil.copy(f, ds.parent / "elsewhere/0001" / f.name)
    (ds / "image_sets/train.txt").write_text("0000/../../../elsewhere/0001/000001\n")


def _link_out(d: Path, c: Callable) -> list[str]:
    src = c("coco")
    (d / "outside.png").write_bytes((src / "images/0.png").read_bytes())
    os.symlink(d / "outside.png", src / "images/link.png")
    coco_edit(src / "annotations.json", _set(["images", 0, "file_name"], "images/link.png"))
    return ["transmixup", str(src / "annotations.json"), "--out", str(d / "out")]


def _truncated_jpeg(d: Path, c: Callable) -> list[str]:
    src = c("coco")
    img = cv2.imread(str(src / "images/0.png"))
    ok, buf = cv2.imencode(".jpg", img)
    (src / "images/0.jpg").write_bytes(buf.tobytes()[: len(buf) // 2])
    coco_edit(src / "annotations.json", _set(["images", 0, "file_name"], "images/0.jpg"))
    return ["transmixup", str(src / "annotations.json"), "--out", str(d / "out")]


def _bad_spec(text: bytes) -> Callable[[Path, Callable], list[str]]:
    def setup(d: Path, c: Callable) -> list[str]:
        specs = d / "specs"
        shutil.copytree(Path(__file__).resolve().parent.parent / "part_specs", specs)
        (specs / "mallet.yaml").write_bytes(text)
        ds = c("ycbv")
        return ["parts-from-poses", str(ds), "--specs", str(specs), "--out", str(d / "out")]
    return setup


def _resume_into(target: Callable[[Path, Callable], Path]) -> Callable:
    def setup(d: Path, c: Callable) -> list[str]:
        out = target(d, c)
        return ["render", "--out", str(out), "--resume", "--scenes", "1", "--views", "1",
                "--resolution", "80x60"]
    return setup


def _changed_spec_resume(d: Path, c: Callable) -> list[str]:
    specs = d / "specs"
    shutil.copytree(Path(__file__).resolve().parent.parent / "part_specs", specs)
    args = _render(d, "--objects", "mallet", "--config", yaml_cfg(d, f"specs: {specs}\n"))
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    (d / "out/dataset.json").unlink()
    spec = specs / "mallet.yaml"
    spec.write_text(spec.read_text().replace("name: head", "name: striker"))
    return [*args, "--resume"]


def _changed_coco_resume(d: Path, c: Callable) -> list[str]:
    src = c("coco")
    args = ["transmixup", str(src / "annotations.json"), "--num-images", "4", "--out",
            str(d / "out")]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    coco_edit(src / "annotations.json", _set(["categories", 0, "name"], "renamed"))
    return [*args, "--resume"]


def _locked(d: Path, c: Callable) -> list[str]:
    from datagen.run.runner import RunLock

    args = _render(d)
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    (d / "out/dataset.json").unlink()
    d.joinpath("lock").write_text("")  # keeps the lock object alive for the row
    _LOCKS.append(RunLock(d / "out"))
    return [*args, "--resume"]


_LOCKS: list = []


def _preds(d: Path, T: list) -> str:
    """A pose prediction file for image 1 of the render fixture."""
    p = d / "pred.json"
    p.write_text(json.dumps([{"image_id": 1, "object": 101, "T_cam": T}]))
    return str(p)


def _results(d: Path, c: Callable, seg: dict, score: float = 0.9) -> str:
    """A COCO results list of one mask for image 1 of the render fixture."""
    cat = json.loads((c("render") / "coco/objects.json").read_text())["categories"][0]["id"]
    p = d / "results.json"
    p.write_text(json.dumps([{"image_id": 1, "category_id": cat, "segmentation": seg,
                              "score": score}]))
    return str(p)


def _templates(d: Path, mask: str) -> str:
    """A `datagen templates`-style folder with one template of category 1."""
    (d / "t" / "001").mkdir(parents=True)
    cv2.imwrite(str(d / "t/001/a.png"), np.full((9, 9), 255, np.uint8))
    (d / "t" / "templates.json").write_text(json.dumps(
        {"templates": [{"category_id": 1, "mask": mask}]}))
    return str(d / "t")


ROWS: dict[str, Row] = {
    # -- security: nothing read or written outside its root
    "templates: category name with ../": Row(lambda d, c: [
        "templates", str(coco_edit(c("coco") / "annotations.json",
                                   _set(["categories", 0, "name"], "../../../escaped"))),
        "--out", str(d / "out"), "--shots", "3"], 0, ""),
    "templates: absolute category name": Row(lambda d, c: [
        "templates", str(coco_edit(c("coco") / "annotations.json",
                                   _set(["categories", 0, "name"], EVIL))),
        "--out", str(d / "out"), "--shots", "3"], 0, ""),
    "pfp: a truncated colour PNG (labelled, then failed validate)": Row(lambda d, c: _pfp(
        d, c, "ycbv", lambda ds: _truncate(ds / "data/0000/000001-color.png", 3000)), 2,
        "colour image cannot be decoded"),
    "pfp: an image-set line repeated (the frame was labelled twice)": Row(lambda d, c: _pfp(
        d, c, "ycbv", lambda ds: (ds / "image_sets" / "train.txt").write_text(
            "0000/000001\n0000/000001\n"), "--split", "train"), 2, "is listed again"),
    "pfp: image-set line climbing out": Row(lambda d, c: _pfp(
        d, c, "ycbv", _image_sets_escape, "--split", "train"), 2, "is not a frame key"),
    "pfp --ycbv-compat: image-set line climbing out": Row(lambda d, c: _pfp(
        d, c, "ycbv", _image_sets_escape, "--split", "train", "--ycbv-compat"), 2,
        "is not a frame key"),
    "transmixup: --region outside the images (0 pasted, exit 0)": Row(lambda d, c: _coco(
        d, c, lambda data: None, "--region", "-10,-10,5,5"), 2, "outside shot image"),
    "transmixup: file_name ../": Row(lambda d, c: _coco(
        d, c, _set(["images", 0, "file_name"], "../outside.png")), 2,
        "must be a path inside"),
    "transmixup: file_name /etc/passwd": Row(lambda d, c: _coco(
        d, c, _set(["images", 0, "file_name"], "/etc/passwd")), 2, "must be a path inside"),
    "transmixup: file_name through a link": Row(_link_out, 2, "leads outside"),
    "transmixup: polygon at 1e9": Row(lambda d, c: _coco(
        d, c, _set(["annotations", 0, "segmentation"], [[0, 0, 1e9, 0, 1e9, 1e9]])), 2,
        "far outside"),
    "templates: polygon at 1e9": Row(lambda d, c: [
        "templates", str(coco_edit(c("coco") / "annotations.json",
                                   _set(["annotations", 0, "segmentation"],
                                        [[0, 0, 1e9, 0, 1e9, 1e9]]))),
        "--out", str(d / "out")], 2, "far outside"),
    "transmixup: garbage RLE string": Row(lambda d, c: _coco(
        d, c, _set(["annotations", 0, "segmentation", "counts"], "0o0o0o0o0o")), 2, "RLE"),
    # -- bad values refused before anything is written
    "render: NaN camera yaw": Row(lambda d, c: _render(d, "--config", yaml_cfg(
        d, "camera: {yaw_deg: [.nan, 10]}\n")), 2, "finite number"),
    "render: inf camera distance": Row(lambda d, c: _render(d, "--config", yaml_cfg(
        d, "camera: {distance: [0.5, .inf]}\n")), 2, "finite number"),
    "render: an empty --textures (it read the working folder)": Row(
        lambda d, c: _render(d, "--preset", "pr", "--textures", ""), 2, "an empty path"),
    "validate: an empty path": Row(lambda d, c: ["validate", ""], 2, "an empty path"),
    "render: camera 1 mm from the objects": Row(lambda d, c: _render(d, "--config", yaml_cfg(
        d, "camera: {distance: [0.001, 0.002]}\n")), 2, "camera.distance must lie in"),
    "render: NaN target jitter": Row(lambda d, c: _render(d, "--config", yaml_cfg(
        d, "camera: {target_jitter: .nan}\n")), 2, "finite number"),
    "render: NaN support size": Row(lambda d, c: _render(d, "--config", yaml_cfg(
        d, "support_size: [.nan, 0.4]\n")), 2, "finite number"),
    "render: negative seed": Row(lambda d, c: _render(d, "--seed", "-1"), 2, "--seed"),
    "transmixup: --scale inf,inf": Row(lambda d, c: _coco(
        d, c, lambda data: None, "--scale", "inf,inf"), 2, "--scale: Input should be a finite"),
    "transmixup: --alpha nan,0.5 (named alpha.0)": Row(lambda d, c: _coco(
        d, c, lambda data: None, "--alpha", "nan,0.5"), 2, "--alpha: Input should be a finite"),
    "render: zero-byte background": Row(lambda d, c: (
        (d / "bg").mkdir(), (d / "bg/x.png").write_bytes(b""),
        _render(d, "--backgrounds", str(d / "bg"), "--preset", "dr"))[-1], 2, "empty file"),
    "render: a texture that is not an image": Row(lambda d, c: (
        (d / "tex").mkdir(), (d / "tex/x.jpg").write_bytes(b"not a jpeg"),
        _render(d, "--textures", str(d / "tex")))[-1], 2, "cannot be decoded"),
    "render: a texture folder that is missing": Row(lambda d, c: _render(
        d, "--textures", str(d / "none")), 2, "texture folder not found"),
    "render: --supersample 9": Row(lambda d, c: _render(d, "--supersample", "9"), 2,
                                   "less than or equal to 4"),
    "render: NaN intrinsics": Row(lambda d, c: _render(
        d, "--intrinsics", "nan,100,40,30"), 2, "finite number"),
    "render: inf intrinsics": Row(lambda d, c: _render(
        d, "--intrinsics", "100,inf,40,30"), 2, "finite number"),
    "render: zero intrinsics": Row(lambda d, c: _render(
        d, "--intrinsics", "0,0,40,30"), 2, "fx 0 and fy 0 must lie in"),
    "pfp: BOP cam_K NaN": Row(lambda d, c: _pfp(d, c, "bop", lambda ds: json_edit(
        ds / "test/000000/scene_camera.json", _set(["1", "cam_K", 0], float("nan")))), 2,
        "cam_K holds NaN"),
    "pfp: BOP cam_K zeros": Row(lambda d, c: _pfp(d, c, "bop", lambda ds: json_edit(
        ds / "test/000000/scene_camera.json", _set(["1", "cam_K"], [0] * 9))), 2,
        "no positive focal lengths"),
    # -- malformed input: one line, exit 2
    "COCO: an annotation that is not an object": Row(lambda d, c: _coco(
        d, c, lambda data: data["annotations"].append(5)), 2, "is not an object"),
    "COCO: category name with NUL": Row(lambda d, c: _coco(
        d, c, _set(["categories", 0, "name"], "bott\x00le")), 2, "control characters"),
    "COCO: category name of 300 characters": Row(lambda d, c: _coco(
        d, c, _set(["categories", 0, "name"], "x" * 300)), 2, "300 characters long"),
    "YCB-Video: poses as strings": Row(lambda d, c: _pfp(d, c, "ycbv", lambda ds: meta_edit(
        ds / "data/0000/000001-meta.mat", poses="abc")), 2, "'poses'"),
    "YCB-Video: intrinsic_matrix as a string": Row(lambda d, c: _pfp(
        d, c, "ycbv", lambda ds: meta_edit(ds / "data/0000/000001-meta.mat",
                                           intrinsic_matrix="K")), 2,
        "camera matrix must be 9 numbers"),
    "YCB-Video: factor_depth as a string": Row(lambda d, c: _pfp(
        d, c, "ycbv", lambda ds: meta_edit(ds / "data/0000/000001-meta.mat",
                                           factor_depth="10000")), 2, "'factor_depth'"),
    "YCB-Video: factor_depth empty": Row(lambda d, c: _pfp(
        d, c, "ycbv", lambda ds: meta_edit(ds / "data/0000/000001-meta.mat",
                                           factor_depth=np.zeros((0, 0)))), 2,
        "'factor_depth' must be one number"),
    "YCB-Video: NaN cls_indexes": Row(lambda d, c: _pfp(d, c, "ycbv", lambda ds: meta_edit(
        ds / "data/0000/000001-meta.mat", cls_indexes=np.array([[1.0], [np.nan], [3.0]]))),
        2, "'cls_indexes' holds NaN"),
    "BOP: image key abc": Row(lambda d, c: _pfp(d, c, "bop", lambda ds: json_edit(
        ds / "test/000000/scene_gt.json", lambda g: g.update(abc=g.pop("0")))), 2,
        "'abc' is not an image id"),
    "BOP: scene_gt {0: 5}": Row(lambda d, c: _pfp(d, c, "bop", lambda ds: json_edit(
        ds / "test/000000/scene_gt.json", _set(["0"], 5))), 2,
        "expected a list of ground-truth objects"),
    "render: non-UTF-8 config": Row(lambda d, c: (
        (d / "scene.yaml").write_bytes(b"scenes: 1\n# caf\xe9\n"),
        _render(d, "--config", str(d / "scene.yaml")))[-1], 2, "not UTF-8"),
    "pfp: non-UTF-8 spec": Row(_bad_spec(b"name: mallet\n# caf\xe9\n"), 2, "not UTF-8"),
    "render: --out is a file": Row(lambda d, c: (
        (d / "out").write_text("x"), _render(d))[-1], 2, "--out is a file"),
    "render: --out is a dangling link": Row(lambda d, c: (
        os.symlink(d / "nowhere", d / "out"), _render(d))[-1], 2, "link to nothing"),
    "demo: --out is a file": Row(lambda d, c: (
        (d / "out").write_text("x"), ["demo", "--out", str(d / "out")])[-1], 2,
        "--out is a file"),
    "transmixup: --out is a file": Row(lambda d, c: (
        (d / "out").write_text("x"), _coco(d, c, lambda data: None))[-1], 2,
        "--out is a file"),
    "pfp: --out is a file": Row(lambda d, c: (
        (d / "out").write_text("x"), _pfp(d, c, "ycbv", lambda ds: None))[-1], 2,
        "--out is a file"),
    "templates: --out is a file": Row(lambda d, c: (
        (d / "out").write_text("x"),
        ["templates", str(c("coco") / "annotations.json"), "--out", str(d / "out")])[-1],
        2, "--out is a file"),
    "sample-dataset: out is a dangling link": Row(lambda d, c: (
        os.symlink(d / "nowhere", d / "out"), ["sample-dataset", str(d / "out")])[-1], 2,
        "link to nothing"),
    # -- accepted silently before, refused now
    "COCO: duplicate image ids": Row(lambda d, c: _coco(
        d, c, _set(["images", 1, "id"], 10)), 2, "image id 10 is used twice"),
    "COCO: duplicate category ids": Row(lambda d, c: _coco(
        d, c, lambda data: data["categories"].append({"id": 1, "name": "again"})), 2,
        "category id 1 is used twice"),
    "COCO: duplicate annotation ids": Row(lambda d, c: _coco(
        d, c, _set(["annotations", 1, "id"], 100)), 2, "annotation id 100 is used twice"),
    "COCO: NaN polygon": Row(lambda d, c: _coco(
        d, c, _set(["annotations", 0, "segmentation"], [[0, 0, float("nan"), 0, 5, 5]])), 2,
        "NaN"),
    "COCO: truncated JPEG": Row(_truncated_jpeg, 2, "truncated JPEG"),
    "COCO: width 1920.7": Row(lambda d, c: _coco(d, c, _set(["images", 0, "width"], 160.7)),
                              2, "width must be an integer"),
    "COCO: width true": Row(lambda d, c: _coco(d, c, _set(["images", 0, "width"], True)), 2,
                            "width must be an integer"),
    "YCB-Video: 8-bit depth": Row(lambda d, c: _pfp(d, c, "ycbv", lambda ds: cv2.imwrite(
        str(ds / "data/0000/000001-depth.png"), np.zeros((480, 640), np.uint8))), 2,
        "depth image is uint8, expected uint16"),
    "YCB-Video: RGB depth": Row(lambda d, c: _pfp(d, c, "ycbv", lambda ds: cv2.imwrite(
        str(ds / "data/0000/000001-depth.png"), np.zeros((480, 640, 3), np.uint16))), 2,
        "depth image has 3 channels"),
    "BOP: obj_id 101.5": Row(lambda d, c: _pfp(d, c, "bop", lambda ds: json_edit(
        ds / "test/000000/scene_gt.json", _set(["0", 0, "obj_id"], 101.5))), 2,
        "obj_id must be an integer, got 101.5"),
    "YCB-Video: duplicate cls_indexes": Row(lambda d, c: _pfp(
        d, c, "ycbv", lambda ds: meta_edit(ds / "data/0000/000001-meta.mat",
                                           cls_indexes=np.array([[1.0], [1.0], [3.0]]))), 2,
        "lists class 1 twice"),
    "render: duplicate YAML keys": Row(lambda d, c: _render(d, "--config", yaml_cfg(
        d, "scenes: 1\nscenes: 2\n")), 2, "duplicate key 'scenes'"),
    "pfp: duplicate YAML keys in a spec": Row(_bad_spec(
        b"name: mallet\nname: hammer\nid: 101\n"), 2, "duplicate key 'name'"),
    # -- sizes that would allocate gigabytes or hang
    "COCO: a 40000x40000 image": Row(lambda d, c: _coco(d, c, lambda data: data["images"][0]
                                                        .update(width=40000, height=40000)),
                                     2, "over the limit"),
    "COCO: a 100000x100000 image": Row(lambda d, c: _coco(
        d, c, lambda data: data["images"][0].update(width=100000, height=100000)), 2,
        "over the limit"),
    "render: --resolution 100000x100000": Row(lambda d, c: [
        "render", "--out", str(d / "out"), "--resolution", "100000x100000"], 2,
        "over the limit"),
    "render: fx = 1e12": Row(lambda d, c: _render(d, "--intrinsics", "1e12,1e12,40,30"), 2,
                             "must lie in (0,"),
    "render: --scenes 1e9": Row(lambda d, c: [
        "render", "--out", str(d / "out"), "--scenes", "1000000000"], 2,
        "less than or equal to"),
    "transmixup: --max-pastes 1e8": Row(lambda d, c: _coco(
        d, c, lambda data: None, "--max-pastes", "100000000"), 2, "less than or equal to"),
    # -- resume that cannot go wrong
    "pfp: --out = the dataset, --resume": Row(lambda d, c: [
        "parts-from-poses", str(c("ycbv")), "--out", str(d / "ycbv"), "--ycbv-compat",
        "--resume"], 2, "would hold the input"),
    "pfp: --out inside the dataset": Row(lambda d, c: [
        "parts-from-poses", str(c("ycbv")), "--out", str(d / "ycbv/parts")], 2,
        "inside the dataset"),
    "render: --resume into a foreign folder": Row(_resume_into(lambda d, c: (
        (d / "out").mkdir(), (d / "out/dataset.json").write_text("{\"mine\": 1}"),
        d / "out")[-1]), 2, "not a datagen run"),
    "render: --resume into a transmixup run": Row(lambda d, c: (
        runner.invoke(app, _coco(d, c, lambda data: None)),
        _render(d, "--resume"))[-1], 2, "holds a `transmixup` run"),
    "render: --resume after a spec was edited": Row(_changed_spec_resume, 2,
                                                    "changed inputs"),
    "transmixup: --resume after the COCO file was edited": Row(_changed_coco_resume, 2,
                                                               "changed inputs"),
    "render: a second run into a locked folder": Row(_locked, 2, "another datagen run"),
    # -- the scoring commands read predictions and outputs
    "refer: file_name climbing out": Row(lambda d, c: [
        "refer", str(c("render")), *(coco_edit(c("render") / "coco/objects.json", _set(
            ["images", 0, "file_name"], "../../../etc/passwd")) and [])], 2,
        "is not a path inside the output"),
    "refer: NaN in T_cam_obj": Row(lambda d, c: [
        "refer", str(c("render")), *(coco_edit(c("render") / "coco/objects.json", _set(
            ["annotations", 0, "T_cam_obj"], [[float("nan")] * 4] * 4)) and [])], 2,
        "NaN or inf"),
    "refer: a template reaching into attributes": Row(lambda d, c: [
        "refer", str(c("render")), "--templates", yaml_cfg(d, "class: ['{name.__class__}']")],
        2, "unknown field"),
    "eval poses: NaN in T_cam": Row(lambda d, c: [
        "eval", "poses", str(c("render")), _preds(d, [[float("nan")] * 4] * 4)], 2,
        "NaN or inf"),
    "eval poses: a pose 1e300 m away": Row(lambda d, c: [
        "eval", "poses", str(c("render")), _preds(d, [[1, 0, 0, 1e300], [0, 1, 0, 0],
                                                      [0, 0, 1, 0], [0, 0, 0, 1]])], 2,
        "m from the camera"),
    "eval masks: broken RLE below the score threshold": Row(lambda d, c: [
        "eval", "masks", str(c("render")), _results(d, c, {"size": [120, 160],
                                                           "counts": "\x7f\x7f"}, 0.1)],
        2, "RLE counts"),
    "eval masks: label PNGs at a file_name climbing out": Row(lambda d, c: [
        "eval", "masks", str(coco_edit(c("render") / "coco/objects.json", _set(
            ["images", 0, "file_name"], "../../../etc/passwd"))), str((d / "labels").mkdir()
                                                                    or d / "labels")], 2,
        "is not a path inside the output"),
    "filter: a template mask outside its folder": Row(lambda d, c: [
        "filter", _results(d, c, {"size": [4, 4], "counts": [16]}), "--templates",
        _templates(d, "../../../etc/passwd"), "--out", str(d / "out" / "kept.json")], 2,
        "leaves the templates folder"),
    "filter: an RLE of 10^12 pixels": Row(lambda d, c: [
        "filter", str((d / "r.json").write_text(json.dumps([{
            "image_id": 1, "category_id": 1, "segmentation": {"size": [10**6, 10**6],
                                                             "counts": [10**12]}}])) and
                       d / "r.json"), "--templates", _templates(d, "001/a.png"), "--out",
        str(d / "out" / "kept.json")], 2, "over the limit"),
    # -- second pass: the scoring and viewing commands, the run layer
    "eval masks: GT annotations a dict": Row(lambda d, c: [
        "eval", "masks", str(coco_edit(c("render") / "coco/objects.json",
                                       _set(["annotations"], {}))),
        _results(d, c, {"size": [120, 160], "counts": [19200]})], 2,
        "not a COCO instance file"),
    "eval masks: GT image id a string": Row(lambda d, c: [
        "eval", "masks", str(coco_edit(c("render") / "coco/objects.json",
                                       _set(["images", 0, "id"], "one"))),
        _results(d, c, {"size": [120, 160], "counts": [19200]})], 2, "needs an integer id"),
    "eval masks: GT without images": Row(lambda d, c: [
        "eval", "masks", str(coco_edit(c("render") / "coco/objects.json", lambda g: g.update(
            images=[], annotations=[]))), _results(d, c, {"size": [120, 160],
                                                          "counts": [19200]})], 2,
        "has no images"),
    "eval masks: RLE runs that wrap int64": Row(lambda d, c: [
        "eval", "masks", str(c("render")), _results(d, c, {"size": [120, 160],
                                                           "counts": [2**63, 2**63]})], 2,
        "longer than the image"),
    "eval masks: image_id true": Row(lambda d, c: [
        "eval", "masks", str(c("render")), str(json_edit(Path(_results(
            d, c, {"size": [120, 160], "counts": [19200]})), _set([0, "image_id"], True))
            or d / "results.json")], 2, "is not an image of the ground truth"),
    "show: NaN in a bbox": Row(lambda d, c: [
        "show", str(c("render")), "--out", str(d / "out.png"), *(coco_edit(
            c("render") / "coco/objects.json", _set(["annotations", 0, "bbox"],
                                                    [float("nan"), 0, 1, 1])) and [])], 2,
        "bbox must be 4 finite numbers"),
    "report: a category name matplotlib would parse as mathtext": Row(lambda d, c: [
        "report", str(c("render")), "--out", str(d / "out"), *(coco_edit(
            c("render") / "coco/objects.json", _set(["categories", 0, "name"],
                                                    "$\\frac{a")) and [])], 0, ""),
    "refer: YAML nested 20,000 deep": Row(lambda d, c: [
        "refer", str(c("render")), "--templates", yaml_cfg(d, "[" * 20000 + "]" * 20000)],
        2, "nested too deeply"),
    "refer: fx = fy = 0": Row(lambda d, c: [
        "refer", str(c("render")), "--xyz", *(coco_edit(
            c("render") / "coco/objects.json", lambda g: [im.update(
                cam_K=[0, 0, 80, 0, 0, 60, 0, 0, 1]) for im in g["images"]]) and [])], 2,
        "fx 0 and fy 0 must lie in"),
    "eval poses: --out onto the GT manifest": Row(lambda d, c: [
        "eval", "poses", str(c("render")), _preds(d, np.eye(4).tolist()), "--out",
        str(c("render") / "dataset.json")], 2, "is inside the dataset"),
    "eval poses: --out onto the predictions": Row(lambda d, c: [
        "eval", "poses", str(c("render")), _preds(d, np.eye(4).tolist()), "--out",
        str(d / "pred.json")], 2, "would overwrite the input"),
    "eval poses: --out an existing folder": Row(lambda d, c: [
        "eval", "poses", str(c("render")), _preds(d, np.eye(4).tolist()), "--out",
        str((d / "out").mkdir() or d / "out")], 2, "is a folder"),
    "eval poses: --symmetric with a typo": Row(lambda d, c: [
        "eval", "poses", str(c("render")), _preds(d, np.eye(4).tolist()), "--symmetric",
        "malet"], 2, "not an object of the ground truth"),
    "eval poses: a part_id the object does not have": Row(lambda d, c: [
        "eval", "poses", str(c("render")), str(json_edit(Path(_preds(d, np.eye(4).tolist())),
                                                         _set([0, "part_id"], 99))
                                               or d / "pred.json")], 2, "parts are"),
    "filter: its _report.json onto the predictions": Row(lambda d, c: [
        "filter", str(Path(_results(d, c, {"size": [4, 4], "counts": [16]})).rename(
            d / "kept_report.json")), "--templates", _templates(d, "001/a.png"), "--out",
        str(d / "kept.json")], 2, "would overwrite the input"),
    "show: --out onto a dataset image": Row(lambda d, c: [
        "show", str(c("render")), "--out", str(c("render") / "train/000000/rgb/000000.png")],
        2, "is inside the dataset"),
}



# -- third pass: --overwrite never deletes or replaces what a command reads -------------------
def _keep(folder: Path) -> Path:
    """A folder of someone's files (what a link may point to)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "keep.txt").write_text("not datagen's")
    return folder


def _ours(folder: Path) -> Path:
    """A folder datagen wrote, holding a file (what --overwrite may replace)."""
    _keep(folder)
    (folder / ".datagen").write_text("written by datagen report\n")
    return folder


def _link(d: Path, target: Path, name: str = "out") -> Path:
    os.symlink(target, d / name)
    return d / name


def _linked_models(d: Path, c: Callable) -> list[str]:
    """A YCB-Video dataset whose models/ is a link to a folder elsewhere, as people keep
    large meshes; --out is that folder."""
    ds = c("ycbv")
    shutil.move(ds / "models", d / "meshes")
    _link(ds, d / "meshes", "models")
    return ["parts-from-poses", str(ds), "--out", str(d / "meshes"), "--overwrite"]


def _linked_image(d: Path, c: Callable) -> list[str]:
    """An output whose first image is a link to a file elsewhere; --out is that folder."""
    ds = c("render")
    img = ds / "train/000000/rgb/000000.png"
    shutil.move(img, _keep(d / "elsewhere") / "000000.png")
    os.symlink(d / "elsewhere/000000.png", img)
    return ["report", str(ds), "--out", str(d / "elsewhere"), "--overwrite"]


def _templates_in(sub: str, *extra: str) -> Callable[[Path, Callable], list[str]]:
    """refer with its --templates file inside the refer/ (or xyz/) it replaces."""
    def setup(d: Path, c: Callable) -> list[str]:
        from datagen.jobs.refer import DEFAULT_TEMPLATES

        ds = c("render")
        (ds / sub).mkdir()
        shutil.copy(DEFAULT_TEMPLATES, ds / sub / "mine.yaml")
        return ["refer", str(ds), "--templates", str(ds / sub / "mine.yaml"), "--overwrite",
                *extra]
    return setup


def _capture_models_out(d: Path, c: Callable) -> list[str]:
    ds = c("ycbv")
    return ["label-icp", str(ds / "data/0000"), "--objects", "mallet", "--out",
            str(ds / "models"), "--overwrite"]


OVERWRITE_ROWS: dict[str, Row] = {
    "demo: --out a link to a folder, --overwrite": Row(lambda d, c: [
        "demo", "--out", str(_link(d, _keep(d / "theirs"))), "--overwrite", "--images", "1",
        "--resolution", "64x48", "--objects", "mallet"], 0, ""),
    "render: --out a link to a folder, --overwrite": Row(lambda d, c: _render(
        d, "--out", str(_link(d, _keep(d / "theirs"))), "--overwrite"), 0, ""),
    "render: --config inside --out, --overwrite": Row(lambda d, c: _render(
        d, "--config", yaml_cfg(_keep(d / "out"), "scenes: 1\n"), "--overwrite"), 2,
        "would hold the input"),
    "transmixup: --out the images it reads, --overwrite": Row(lambda d, c: [
        "transmixup", str(c("coco") / "annotations.json"), "--num-images", "2", "--out",
        str(c("coco") / "images"), "--overwrite"], 2, "would hold the input"),
    "transmixup: --out a link to a folder, --overwrite": Row(lambda d, c: _coco(
        d, c, lambda data: None, "--overwrite", "--out",
        str(_link(d, _keep(d / "theirs")))), 0, ""),
    "pfp: --out the folder the dataset's models/ links to, --overwrite": Row(
        _linked_models, 2, "would hold the input"),
    "pfp: --out a link to a folder, --overwrite": Row(lambda d, c: _pfp(
        d, c, "ycbv", lambda ds: None, "--overwrite", "--out",
        str(_link(d, _keep(d / "theirs")))), 0, ""),
    "label-icp: --out the models it reads, --overwrite": Row(_capture_models_out, 2,
                                                             "would hold the input"),
    "sample-dataset: --models OUT, --overwrite": Row(lambda d, c: [
        "sample-dataset", str(_keep(d / "out")), "--models", str(d / "out"), "--overwrite",
        "--scenes", "1", "--frames", "1"], 2, "would hold the input"),
    "sample-dataset: --models a link to OUT, --overwrite": Row(lambda d, c: [
        "sample-dataset", str(_keep(d / "out")), "--models", str(_link(d, d / "out", "m")),
        "--overwrite", "--scenes", "1", "--frames", "1"], 2, "would hold the input"),
    "sample-dataset --layout capture: --models OUT, --overwrite": Row(lambda d, c: [
        "sample-dataset", str(_keep(d / "out")), "--layout", "capture", "--models",
        str(d / "out"), "--overwrite", "--frames", "2"], 2, "would hold the input"),
    "report: --out the folder an image links to, --overwrite": Row(_linked_image, 2,
                                                                   "would hold the input"),
    "refer: --templates inside the refer/ it replaces": Row(_templates_in("refer"), 2,
                                                            "would hold the input"),
    "refer --xyz: --templates inside the xyz/ it replaces": Row(_templates_in(
        "xyz", "--xyz"), 2, "would hold the input"),
}
ROWS.update(OVERWRITE_ROWS)


# -- third pass: strict values, duplicates, tampered outputs, malformed files, resume --------
def _video(d: Path, c: Callable, edit: Callable[[Path], object], *extra: str) -> list[str]:
    """label-icp of the YCB-Video fixture's video, its folder edited first."""
    ds = c("ycbv")
    edit(ds / "data/0000")
    return ["label-icp", str(ds / "data/0000"), "--objects", "mallet", "--out", str(d / "out"),
            *extra]


def _frame_twice(video: Path) -> None:
    for kind in ("meta.mat", "color.png", "depth.png", "label.png"):
        shutil.copy(video / f"000001-{kind}", video / f"1-{kind}")


def _scaled_rotation(video: Path) -> None:
    Rt = loadmat(str(video / "000002-meta.mat"))["rotation_translation_matrix"]
    meta_edit(video / "000002-meta.mat",
              rotation_translation_matrix=np.hstack([Rt[:, :3] * 1.05, Rt[:, 3:]]))


def _far_camera(video: Path) -> None:
    Rt = loadmat(str(video / "000002-meta.mat"))["rotation_translation_matrix"]
    meta_edit(video / "000002-meta.mat",
              rotation_translation_matrix=np.hstack([Rt[:, :3], [[1e300], [0], [0]]]))


def _ycbv_preds(d: Path, c: Callable, mat: dict | None = None,
                points: str | None = None) -> list[str]:
    """eval poses on the YCB-Video fixture: a results .mat for frame 0000/000001 (PoseCNN's
    fields), or a JSON prediction; the mallet's points.xyz written as given."""
    from scipy.io import savemat

    ds = c("ycbv")
    if points is not None:
        (ds / "models/mallet/points.xyz").write_text(points)
    if mat is None:
        return ["eval", "poses", str(ds), str(json_edit(Path(_preds(d, [
            [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.5], [0, 0, 0, 1]])), lambda p: p[0].update(
            image_id=None, scene_id=0, im_id=1, object="mallet")) or d / "pred.json")]
    (d / "results/0000").mkdir(parents=True)
    fields = {"poses": np.array([[1.0, 0, 0, 0, 0, 0, 0.5]]), "rois": np.array([[0, 1.0]]),
              **mat}  # (a field set to None is left out)
    savemat(str(d / "results/0000/000001.mat"),
            {k: v for k, v in fields.items() if v is not None})
    return ["eval", "poses", str(ds), str(d / "results")]


def _view_edit(view: str, fn: Callable[[dict], object], image: bool = False
               ) -> Callable[[Path], None]:
    """An editor of coco/<view>.json's first annotation (or first image, in every view)."""
    def edit(ds: Path) -> None:
        for v in (("objects", "parts", "affordances") if image else (view,)):
            coco_edit(ds / "coco" / f"{v}.json",
                      lambda g: fn(g["images"][0] if image else g["annotations"][0]))
    return edit


def _tampered(cmd: str, edit: Callable[[Path], object], *extra: str
              ) -> Callable[[Path, Callable], list[str]]:
    """show, report or refer on a copy of the render fixture broken by `edit`."""
    def setup(d: Path, c: Callable) -> list[str]:
        ds = c("render")
        edit(ds)
        return {"show": ["show", str(ds), "--out", str(d / "out.png"), *extra],
                "report": ["report", str(ds), "--out", str(d / "out"), *extra],
                "refer": ["refer", str(ds), *extra]}[cmd]
    return setup


def _small_rgb(ds: Path) -> None:
    cv2.imwrite(str(ds / "train/000000/rgb/000000.png"), np.zeros((30, 40, 3), np.uint8))


def _manifest_edit(fn: Callable[[dict], object]) -> Callable[[Path], None]:
    return lambda ds: json_edit(ds / "dataset.json", fn)


def _tiny_photo(kind: str, w: int, h: int) -> Callable[[Path, Callable], list[str]]:
    def setup(d: Path, c: Callable) -> list[str]:
        (d / "photos").mkdir()
        cv2.imwrite(str(d / "photos/a.png"), np.full((h, w, 3), 128, np.uint8))
        return _render(d, f"--{kind}", str(d / "photos"), "--preset", "dr")
    return setup


def _rerun(d: Path, first: list[str], then: list[str]) -> list[str]:
    res = runner.invoke(app, first)
    assert res.exit_code == 0, res.output
    return then


def _bop_scene_named(name: str) -> Callable[[Path, Callable], list[str]]:
    return lambda d, c: _pfp(d, c, "bop", lambda ds: (ds / "test/000000").rename(
        ds / "test" / name))


THIRD_ROWS: dict[str, Row] = {
    # -- silent wrong results: refused now
    "render: clutter_per_scene: [true, 2]": Row(lambda d, c: _render(d, "--config", yaml_cfg(
        d, "clutter_per_scene: [true, 2]\n")), 2, "valid integer"),
    "render: views: true": Row(lambda d, c: [
        "render", "--out", str(d / "out"), "--scenes", "1", "--resolution", "80x60",
        "--config", yaml_cfg(d, "views: true\n")], 2, "valid integer"),
    "render: supersample: true": Row(lambda d, c: _render(d, "--config", yaml_cfg(
        d, "supersample: true\n")), 2, "valid integer"),
    "render: shadows: 1": Row(lambda d, c: _render(d, "--config", yaml_cfg(
        d, "shadows: 1\n")), 2, "valid boolean"),
    "render: camera distance [true, 1]": Row(lambda d, c: _render(d, "--config", yaml_cfg(
        d, "camera: {distance: [true, 1]}\n")), 2, "valid number"),
    "render: --objects mallet,mallet": Row(lambda d, c: _render(
        d, "--objects", "mallet,mallet"), 2, "'mallet' twice"),
    "sample-dataset: --objects mallet,mallet": Row(lambda d, c: [
        "sample-dataset", str(d / "out"), "--objects", "mallet,mallet", "--scenes", "1",
        "--frames", "1"], 2, "'mallet' twice"),
    "sample-dataset --layout capture: --objects mallet,mallet": Row(lambda d, c: [
        "sample-dataset", str(d / "out"), "--layout", "capture", "--objects",
        "mallet,mallet", "--frames", "2"], 2, "'mallet' twice"),
    "label-icp: a YCB-Video video with two files for one frame": Row(lambda d, c: _video(
        d, c, _frame_twice), 2, "two meta files for frame 1"),
    "label-icp: a trajectory matrix that is not a rotation": Row(lambda d, c: _video(
        d, c, _scaled_rotation), 2, "not orthonormal"),
    "eval poses: a key twice in a prediction": Row(lambda d, c: [
        "eval", "poses", str(c("render")), str((d / "pred.json").write_text(
            '[{"image_id": 1, "object": 101, "object": 102, "T_cam": [[1, 0, 0, 0], '
            '[0, 1, 0, 0], [0, 0, 1, 0.5], [0, 0, 0, 1]]}]') and d / "pred.json")], 2,
        "'object' appears twice"),
    "eval poses: no prediction is of a frame of the ground truth": Row(lambda d, c: [
        "eval", "poses", str(c("render")), str(json_edit(Path(_preds(d, np.eye(4).tolist())),
                                                         _set([0, "image_id"], None)) or
                                               json_edit(d / "pred.json", lambda p: p[0].update(
                                                   scene_id=7, im_id=99)) or d / "pred.json")],
        2, "none of the 1 predictions"),
    "filter: category_id 1.7 in templates.json": Row(lambda d, c: [
        "filter", _results(d, c, {"size": [4, 4], "counts": [16]}), "--templates",
        str(json_edit(Path(_templates(d, "001/a.png")) / "templates.json", _set(
            ["templates", 0, "category_id"], 1.7)) or d / "t"), "--out",
        str(d / "out" / "kept.json")], 2, "category_id must be an integer"),
    "report: NaN area": Row(_tampered("report", _view_edit(
        "objects", lambda a: a.update(area=float("nan")))), 2, "area must be"),
    "show --view parts --poses: part_id 'x'": Row(_tampered("show", _view_edit(
        "parts", lambda a: a.update(part_id="x")), "--view", "parts", "--poses"), 2,
        "part_id must be an integer"),
    # -- tracebacks before: one line now
    "label-icp: empty factor_depth": Row(lambda d, c: _video(d, c, lambda v: meta_edit(
        v / "000001-meta.mat", factor_depth=np.zeros((0, 0))), "--fuse-only"), 2,
        "'factor_depth' must be one number"),
    "label-icp: a camera 1e300 m away": Row(lambda d, c: _video(d, c, _far_camera), 2,
                                            "from the origin"),
    "eval poses: results .mat poses as strings": Row(lambda d, c: _ycbv_preds(
        d, c, {"poses": "abc"}), 2, "'poses' must be"),
    "eval poses: results .mat cls_indexes as strings": Row(lambda d, c: _ycbv_preds(
        d, c, {"rois": None, "cls_indexes": "a"}), 2, "'cls_indexes' must be"),
    "eval poses: results .mat rois with one column": Row(lambda d, c: _ycbv_preds(
        d, c, {"rois": np.array([[1.0]])}), 2, "'rois' must be N x 6"),
    "eval poses: points.xyz empty": Row(lambda d, c: _ycbv_preds(d, c, points=""), 2,
                                        "points.xyz must hold at least one point"),
    "eval poses: points.xyz with 2 columns": Row(lambda d, c: _ycbv_preds(
        d, c, points="0.1 0.2\n0.3 0.4\n"), 2, "points.xyz must hold at least one point"),
    "show: bbox missing": Row(_tampered("show", _view_edit(
        "objects", lambda a: a.pop("bbox"))), 2, "bbox must be"),
    "show: bbox 1e300": Row(_tampered("show", _view_edit(
        "objects", lambda a: a.update(bbox=[0, 0, 1e300, 1e300]))), 2, "lies outside"),
    "show --poses: NaN T_cam_obj": Row(_tampered("show", _view_edit(
        "objects", lambda a: a.update(T_cam_obj=[[float("nan")] * 4] * 4)), "--poses"), 2,
        "NaN"),
    "show --poses: cam_K all zeros": Row(_tampered("show", _view_edit(
        "objects", lambda im: im.update(cam_K=[0] * 9), image=True), "--poses"), 2,
        "not a pinhole matrix"),
    "show --view parts --poses: a 3x3 T_cam_part": Row(_tampered("show", _view_edit(
        "parts", lambda a: a.update(T_cam_part=np.eye(3).tolist())), "--view", "parts",
        "--poses"), 2, "must be a 4x4"),
    "report: bbox missing": Row(_tampered("report", _view_edit(
        "objects", lambda a: a.pop("bbox"))), 2, "bbox must be"),
    "report: area missing": Row(_tampered("report", _view_edit(
        "objects", lambda a: a.pop("area"))), 2, "area must be"),
    "report: a 3x3 T_cam_obj": Row(_tampered("report", _view_edit(
        "objects", lambda a: a.update(T_cam_obj=np.eye(3).tolist()))), 2, "must be a 4x4"),
    "report: yaw_deg an int": Row(_tampered("report", _manifest_edit(
        lambda m: m["scenes"]["camera"].update(yaw_deg=5))), 2, "must be a histogram"),
    "refer: bbox missing": Row(_tampered("refer", _view_edit(
        "objects", lambda a: a.pop("bbox"))), 2, "bbox must be"),
    "refer: object_ann_id missing": Row(_tampered("refer", _view_edit(
        "parts", lambda a: a.pop("object_ann_id"))), 2, "object_ann_id is missing"),
    "refer: im_id 'x'": Row(_tampered("refer", _view_edit(
        "objects", lambda im: im.update(im_id="x"), image=True)), 2,
        "im_id must be an integer"),
    "refer: scene_id null": Row(_tampered("refer", _view_edit(
        "objects", lambda im: im.update(scene_id=None), image=True)), 2,
        "scene_id must be an integer"),
    "refer: an rgb image of the wrong size": Row(_tampered("refer", _small_rgb), 2,
                                                 "the COCO file says 160x120"),
    "render: -j 10000000000": Row(lambda d, c: _render(d, "-j", "10000000000"), 2,
                                  "Invalid value for '--workers'"),
    "render: a 4x3 texture": Row(_tiny_photo("textures", 4, 3), 2, "at least 16"),
    "render: a 1x1 background": Row(_tiny_photo("backgrounds", 1, 1), 2, "at least 16"),
    "pfp: a BOP scene folder named '²'": Row(_bop_scene_named("²"), 2, "no frames"),
    # -- a refused --resume says why; the non-empty refusal offers only what would work
    "render: --resume with another --views": Row(lambda d, c: _rerun(
        d, (_render(d, "--objects", "mallet")),
        [*_render(d, "--objects", "mallet"), "--views", "2", "--resume"]), 2,
        "render.views 1 -> 2"),
    "render: over a finished run with other options": Row(lambda d, c: _rerun(
        d, _render(d, "--objects", "mallet"), [*_render(d, "--objects", "mallet"), "--views",
                                               "2"]), 2, "--resume would not fit"),
}
ROWS.update(THIRD_ROWS)


# -- fourth pass: what a run reads through a link into --out, or from a --models folder -----
def _link_into(out: Path, src: Path, datagen_run: Path | None = None) -> Path:
    """Move the input file `src` into `out` (someone's folder, or a copy of an earlier datagen
    output) and leave a link to it where it was: the command reads it through the link."""
    if datagen_run is not None:
        shutil.copytree(datagen_run, out, symlinks=True)
    _keep(out)
    shutil.move(src, out / src.name)
    os.symlink(out / src.name, src)
    return out


def _demo(*args: str) -> list[str]:
    return ["demo", "--images", "1", "--resolution", "64x48", "--objects", "mallet",
            "--overwrite", *args]


def _bake(ds: Path, out: Path) -> list[str]:
    return ["bake-textures", str(ds / "data/0000"), "--models", str(ds / "models"),
            "--resolution", "16", "--out", str(out), "--overwrite"]


def _moved_depth(d: Path, c: Callable) -> list[str]:
    """refer --xyz on an output whose first depth image is a link into its xyz/."""
    ds = c("render")
    (ds / "xyz").mkdir()
    _link_into(ds / "xyz", ds / "train/000000/depth/000000.png")
    return ["refer", str(ds), "--xyz", "--overwrite"]


def _spec_copy(d: Path, name: str = "mallet.yaml") -> Path:
    shutil.copy(Path(__file__).parents[1] / "part_specs/mallet.yaml", d / name)
    return d / name


def _mesh_beside(d: Path) -> Path:
    """The mallet's spec with its mesh (tools/mallet.obj, found beside the spec first) and a
    texture image beside the mesh."""
    (d / "tools").mkdir()
    shutil.copy(Path(__file__).parents[1] / "meshes/tools/mallet.obj", d / "tools/mallet.obj")
    cv2.imwrite(str(d / "tools/texture_map.png"), np.full((16, 16, 3), 200, np.uint8))
    return _spec_copy(d)


def _loop(path: Path) -> list[str]:
    """`path` (a file a command reads) made a link to itself."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.unlink(missing_ok=True)
    os.symlink(path.name, path)
    return []


def _jpg_too(png: Path) -> list[str]:
    """The frame's colour image also as a JPEG beside it (another picture: which one a
    reader took was not said)."""
    cv2.imwrite(str(png.with_suffix(".jpg") if png.stem.isdigit() else
                    png.with_name(png.name.replace("-color.png", "-color.jpg"))),
                np.zeros((8, 8, 3), np.uint8))
    return []


FOURTH_ROWS: dict[str, Row] = {
    "demo: --out the --models folder, --overwrite": Row(lambda d, c: _demo(
        "--out", str(c("ycbv") / "models"), "--models", str(c("ycbv") / "models")), 2,
        "would hold the input"),
    "demo: --out a folder holding --models, --overwrite": Row(lambda d, c: _demo(
        "--out", str(c("ycbv")), "--models", str(c("ycbv") / "models")), 2,
        "would hold the input"),
    "render: --config's models: inside --out, --overwrite": Row(lambda d, c: _render(
        d, "--out", str(c("ycbv")), "--overwrite", "--config", yaml_cfg(
            d, f"models: [{c('ycbv') / 'models'}]\n")), 2, "would hold the input"),
    "pfp: a frame's image a link into --out, --overwrite": Row(lambda d, c: [
        "parts-from-poses", str(c("ycbv")), "--overwrite", "--out", str(_link_into(
            d / "out", c("ycbv") / "data/0000/000001-color.png"))], 2, "would hold the input"),
    "pfp: a frame's image a link into the earlier run --out holds, --overwrite": Row(
        lambda d, c: ["parts-from-poses", str(c("ycbv")), "--overwrite", "--out", str(
            _link_into(d / "out", c("ycbv") / "data/0000/000001-color.png",
                       c("render")))], 2, "would hold the input"),
    "label-icp: a frame's depth a link into --out, --overwrite": Row(lambda d, c: [
        "label-icp", str(c("ycbv") / "data/0000"), "--objects", "mallet", "--overwrite",
        "--out", str(_link_into(d / "out", c("ycbv") / "data/0000/000002-depth.png"))], 2,
        "would hold the input"),
    "bake-textures: a frame's image a link into --out, --overwrite": Row(lambda d, c: _bake(
        c("ycbv"), _link_into(d / "out", c("ycbv") / "data/0000/000001-color.png")), 2,
        "would hold the input"),
    "bake-textures: a mesh of --models a link into --out, --overwrite": Row(
        lambda d, c: _bake(c("ycbv"), _link_into(
            d / "out", c("ycbv") / "models/mallet/textured_simple.obj")), 2,
        "would hold the input"),
    "refer --xyz: a view's depth a link into the xyz/ it replaces": Row(_moved_depth, 2,
                                                                         "would hold the input"),
    # -- two colour images for one frame: which one was labelled was not said
    "pfp: a BOP frame as both .png and .jpg": Row(lambda d, c: _pfp(
        d, c, "bop", lambda ds: _jpg_too(ds / "test/000000/rgb/000000.png")), 2,
        "two colour images"),
    "pfp: a YCB-Video frame as both -color.png and -color.jpg": Row(lambda d, c: _pfp(
        d, c, "ycbv", lambda ds: _jpg_too(ds / "data/0000/000001-color.png")), 2,
        "two colour images"),
    "pfp: --frames '' (it labelled every frame)": Row(lambda d, c: _pfp(
        d, c, "ycbv", lambda ds: None, "--frames", ""), 2, "names nothing"),
    "sample-dataset: --objects ',' (it used the default objects)": Row(lambda d, c: [
        "sample-dataset", str(d / "out"), "--objects", ","], 2, "names nothing"),
    "eval poses: --symmetric ''": Row(lambda d, c: [
        "eval", "poses", str(c("ycbv")), str(c("ycbv")), "--symmetric", ""], 2,
        "names nothing"),
    "bake-textures: --frames '' (it baked every frame)": Row(lambda d, c: [
        *_bake(c("ycbv"), d / "out"), "--frames", ""], 2, "names nothing"),
    "bake-textures: --objects ',' (it baked every object)": Row(lambda d, c: [
        *_bake(c("ycbv"), d / "out"), "--objects", ","], 2, "names nothing"),
    "bake-textures: a BOP frame as both .png and .jpg": Row(lambda d, c: [
        "bake-textures", str(c("bop") / "test/000000"), "--models", str(c("bop") / "models"),
        "--resolution", "16", "--out", str(d / "out"),
        *_jpg_too(c("bop") / "test/000000/rgb/000000.png")], 2, "two colour images"),
    # -- loops of links: a traceback (RuntimeError) where a path was resolved
    "pfp: a loop of links inside the dataset, --overwrite": Row(lambda d, c: _pfp(
        d, c, "ycbv", lambda ds: os.symlink("loop", ds / "loop"), "--overwrite", "--out",
        str(_ours(d / "out"))), 0, ""),
    "demo: --models a loop of links": Row(lambda d, c: [
        "demo", "--out", str(d / "out"), "--models", str(_link(d, d / "m", "m"))], 2,
        "a loop of links"),
    "pfp: the dataset a loop of links": Row(lambda d, c: [
        "parts-from-poses", str(_link(d, d / "ds", "ds")), "--out", str(d / "out")], 2,
        "a loop of links"),
    "transmixup: a COCO image a loop of links": Row(lambda d, c: [
        "transmixup", str(c("coco") / "annotations.json"), "--num-images", "1", "--out",
        str(d / "out"), *_loop(c("coco") / "images/0.png")], 2, "a loop of links"),
    "report: an image a loop of links": Row(lambda d, c: [
        "report", str(c("render")), "--out", str(d / "out"),
        *_loop(c("render") / "train/000000/rgb/000000.png")], 2, "a loop of links"),
    "refer: an image a loop of links": Row(lambda d, c: [
        "refer", str(c("render")), *_loop(c("render") / "train/000000/rgb/000000.png")], 2,
        "a loop of links"),
    "specs preview: the mesh a loop of links": Row(lambda d, c: [
        "specs", "preview", str(_spec_copy(d)), "--out", str(d / "p.png"), *_loop(
            d / "tools/mallet.obj")], 2, "a loop of links"),
    "filter: a template mask a loop of links": Row(lambda d, c: [
        "filter", _results(d, c, {"size": [4, 4], "counts": [16]}), "--templates",
        _templates(d, "001/a.png"), "--out", str(d / "k.json"), *_loop(d / "t/001/a.png")], 2,
        "a loop of links"),
    # -- paths of the command line that cannot be what they name
    "demo: --models a folder that is not there": Row(lambda d, c: [
        "demo", "--out", str(d / "out"), "--models", str(d / "baked")], 2, "not found"),
    "render: --models a file": Row(lambda d, c: _render(
        d, "--models", str(_spec_copy(d))), 2, "--models names folders"),
    # (held before this pass; rows so that every command with --overwrite has its link case)
    "bake-textures: --out a link to --models, --overwrite": Row(lambda d, c: _bake(
        c("ycbv"), _link(d, c("ycbv") / "models")), 2, "would hold the input"),
    "bake-textures: --out a link to a folder, --overwrite": Row(lambda d, c: _bake(
        c("ycbv"), _link(d, _keep(d / "theirs"))), 0, ""),
    "report: --out a link to a folder, --overwrite": Row(lambda d, c: [
        "report", str(c("render")), "--out", str(_link(d, _keep(d / "theirs"))),
        "--overwrite"], 0, ""),
    "report: --out a link to the output it reads, --overwrite": Row(lambda d, c: [
        "report", str(c("render")), "--out", str(_link(d, c("render"))), "--overwrite"], 2,
        "would hold the input"),
    "specs preview: --out the spec itself": Row(lambda d, c: [
        "specs", "preview", str(_spec_copy(d)), "--out", str(d / "mallet.yaml")], 2,
        "must name a .png"),
    "specs preview: --out the spec, named .png": Row(lambda d, c: [
        "specs", "preview", str(_spec_copy(d, "mallet.png")), "--out", str(d / "mallet.png")],
        2, "would overwrite the input"),
    "specs preview: --out a texture beside the mesh": Row(lambda d, c: [
        "specs", "preview", str(_mesh_beside(d)), "--out", str(d / "tools/texture_map.png")],
        2, "is inside the dataset"),
    "specs preview: --out a folder": Row(lambda d, c: [
        "specs", "preview", str(_spec_copy(d)), "--out", str(_keep(d / "out.png"))], 2,
        "is a folder"),
    "specs preview: --out under a file": Row(lambda d, c: [
        "specs", "preview", str(_spec_copy(d)), "--out", str(d / "mallet.yaml/x.png")], 2,
        "is a file, not a folder"),
}
ROWS.update(FOURTH_ROWS)

def snapshot(root: Path, skip: Path) -> dict[str, tuple[int, int]]:
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and not p.is_symlink() and not p.is_relative_to(skip):
            st = p.stat()
            out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


@pytest.mark.parametrize("name", list(ROWS))
def test_hostile_input(name, fixtures, tmp_path):
    row = ROWS[name]
    d = tmp_path / "row"
    d.mkdir()

    def copy(fixture: str) -> Path:
        dst = d / fixture
        if not dst.exists():
            shutil.copytree(fixtures[fixture], dst, symlinks=True)
        return dst

    args = row.setup(d, copy)
    out = Path(args[args.index("--out") + 1]) if "--out" in args else d / "out"
    before = snapshot(d, out)
    existed = out.exists() or out.is_symlink()
    out_before = snapshot(out, out / ".done") if out.is_dir() else {}
    res = runner.invoke(app, args)
    assert res.exit_code == row.code, res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    after = snapshot(d, out)
    assert after == before, "files outside --out changed: " + str(
        set(after.items()) ^ set(before.items()))
    assert not Path(EVIL).exists() and not list(Path("/tmp").glob("escaped*"))
    if row.code == 2:
        lines = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
        first = lines[0] if lines else res.output.replace("\n", " ")
        assert row.message in first, res.output
        if not existed:
            assert not out.exists() and not out.is_symlink(), "a failed run left --out behind"
        elif out.is_dir():
            assert snapshot(out, out / ".done") == out_before
    else:
        files = [p for p in out.rglob("*") if p.is_file()]  # (links: parts-from-poses's images)
        assert files and all(p.is_symlink() or p.resolve().is_relative_to(out.resolve())
                             for p in files)
    if "/etc/passwd" in name:  # the message tells nothing about files outside the root
        assert "decod" not in res.output and "exist" not in res.output


# -- validate catches what a user would break -----------------------------------------------
def _first_ann(view: str, fn: Callable[[dict], object]) -> Callable[[Path], None]:
    def edit(out: Path) -> None:
        coco_edit(out / f"coco/{view}.json", lambda data: fn(data["annotations"][0]))
    return edit


def _truncate_rgb(out: Path) -> None:
    p = sorted(out.glob("train/*/rgb/*.png"))[0]
    p.write_bytes(p.read_bytes()[:60])


def _zero_amodal(out: Path) -> None:
    p = sorted(out.glob("train/*/mask/*.png"))[0]
    cv2.imwrite(str(p), np.zeros_like(cv2.imread(str(p), -1)))


def _swap_category(out: Path) -> None:
    def fn(data: dict) -> None:
        cats = [c["id"] for c in data["categories"]]
        a = data["annotations"][0]
        a["category_id"] = next(c for c in cats if c != a["category_id"])
    coco_edit(out / "coco/objects.json", fn)


TAMPER: dict[str, tuple[Callable[[Path], object], str]] = {
    "bbox enlarged to the whole image": (_first_ann("objects", lambda a: a.update(
        bbox=[0, 0, 160, 120])), "bbox:"),
    "RGB PNG truncated after its header": (_truncate_rgb, "files:"),
    "amodal mask/ zeroed": (_zero_amodal, "bop:"),
    "cam_K changed": (lambda out: json_edit(out / "train/000000/scene_camera.json",
                                            _set(["0", "cam_K", 0], 200.0)), "cam_K"),
    "a category swapped": (_swap_category, "categories:"),
    "a scene_gt translation moved 100 mm": (lambda out: json_edit(
        out / "train/000000/scene_gt.json",
        lambda g: g["0"][0].update(cam_t_m2c=[v + (100 if k == 0 else 0) for k, v in
                                              enumerate(g["0"][0]["cam_t_m2c"])])), "pose:"),
    "a depth file deleted": (lambda out: next(out.glob("train/*/depth/*.png")).unlink(),
                             "missing depth"),
    "bbox strings": (_first_ann("objects", lambda a: a.update(bbox=["a", "b", "c", "d"])),
                     "bbox:"),
    "a missing segmentation": (_first_ann("parts", lambda a: a.pop("segmentation")),
                               "masks:"),
    "objects.json = []": (lambda out: (out / "coco/objects.json").write_text("[]"),
                          "not a COCO object"),
    "a changed RLE size": (_first_ann("objects", lambda a: a["segmentation"].update(
        size=[10, 10])), "RLE size [10, 10] differs"),
    "a polygon at 1e9": (_first_ann("objects", lambda a: a.update(
        segmentation=[[0, 0, 1e9, 0, 1e9, 1e9]])), "far outside"),
    "the BOP models deleted": (lambda out: [p.unlink() for p in out.glob("models/*.ply")],
                               ".ply missing"),
    "px_count_all below the mask": (lambda out: json_edit(
        out / "train/000000/scene_gt_info.json",
        lambda g: g["0"][0].update(px_count_all=1)), "more than px_count_all"),
    "bbox_visib in COCO's convention": (lambda out: json_edit(
        out / "train/000000/scene_gt_info.json",
        lambda g: g["0"][0].update(bbox_visib=[v + (1 if k >= 2 else 0) for k, v in
                                               enumerate(g["0"][0]["bbox_visib"])])),
        "is not the box of mask_visib"),
    "camera.json fx a bool": (lambda out: json_edit(out / "camera.json", _set(["fx"], True)),
                              "camera.json: needs positive fx"),
    "camera.json cx NaN": (lambda out: json_edit(out / "camera.json",
                                                 _set(["cx"], float("nan"))),
                           "finite cx, cy"),
    # (each of these had passed: "all checks passed")
    "a cam_K of NaN": (lambda out: json_edit(out / "coco/objects.json", _set(
        ["images", 0, "cam_K"], [float("nan")] * 9)), "camera matrix holds NaN"),
    "a cam_K of text": (lambda out: json_edit(out / "coco/objects.json", _set(
        ["images", 0, "cam_K"], "abc")), "camera matrix must be 9 numbers"),
    "a file_name climbing out": (lambda out: json_edit(out / "coco/objects.json", _set(
        ["images", 0, "file_name"], "../render/train/000000/rgb/000000.png")),
        "is not a path inside the output"),
    "an image id of 1e20": (lambda out: json_edit(out / "coco/objects.json", _set(
        ["images", 0, "id"], 10**20)), "over 9223372036854775807"),
    "coco/ deleted": (lambda out: shutil.rmtree(out / "coco"),
                      "listed in dataset.json, missing"),
    "dataset.json deleted": (lambda out: (out / "dataset.json").unlink(),
                             "dataset.json missing"),
}


def test_validate_takes_a_principal_point_at_0(fixtures, tmp_path):
    """cx = 0 is the centre of a 1 px wide image (`render --resolution 1x480` writes it);
    a principal point outside the image is a crop's: both are cameras."""
    out = tmp_path / "render"
    shutil.copytree(fixtures["render"], out)
    json_edit(out / "camera.json", _set(["cx"], 0.0))
    json_edit(out / "camera.json", _set(["cy"], -3.5))
    res = runner.invoke(app, ["validate", str(out)])
    assert res.exit_code == 0 and "camera.json" not in res.output, res.output


@pytest.mark.parametrize("name", list(TAMPER))
def test_validate_reports_a_tampered_output(name, fixtures, tmp_path):
    out = tmp_path / "render"
    shutil.copytree(fixtures["render"], out)
    edit, expected = TAMPER[name]
    res = runner.invoke(app, ["validate", str(out)])
    assert res.exit_code == 0, res.output
    edit(out)
    res = runner.invoke(app, ["validate", str(out)])
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert res.exit_code == 1, res.output
    assert expected in res.output, res.output


def test_usage_errors_are_one_line_from_the_datagen_command(tmp_path):
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-m", "datagen", "render", "--seed", "-1",
                          "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        "error: datagen render: Invalid value for '--seed': Input should be greater than or "
        "equal to 0"]
    assert not (tmp_path / "o").exists()


def test_ycbv_compat_meta_files_are_identical_across_reruns(fixtures, tmp_path):
    import time

    ds = fixtures["ycbv"]
    for k in (1, 2):
        if k == 2:  # savemat's header carries the time to the second: the next second
            t0 = int(time.time())
            while int(time.time()) == t0:
                time.sleep(0.01)
        res = runner.invoke(app, ["parts-from-poses", str(ds), "--out", str(tmp_path / f"o{k}"),
                                  "--ycbv-compat", "--renderer", "tiny"])
        assert res.exit_code == 0, res.output
    a = sorted((tmp_path / "o1").rglob("*-meta.mat"))
    assert a and all(p.read_bytes() == (tmp_path / "o2" / p.relative_to(tmp_path / "o1"))
                     .read_bytes() for p in a)


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for t in Path(f"/proc/{pid}/task").glob("*")
                for c in (t / "children").read_text().split()]
    except OSError:
        return []


@pytest.mark.parametrize("when", ["after the first item", "while the workers start"])
def test_pool_workers_exit_when_the_main_process_is_killed(when, tmp_path):
    """kill -9 of `datagen ... -j 2` must not leave its workers (renderer and models each)
    or the resource tracker running: neither once items are done, nor while the workers
    are still importing (before any of them could bind itself to its parent's life)."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "ds"
    proc = subprocess.Popen([sys.executable, "-m", "datagen", "render", "--out", str(out),
                             "--scenes", "40", "--views", "1", "--resolution", "80x60",
                             "-j", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    if when == "after the first item":
        while time.time() < deadline and not list((out / ".done").glob("0*.json")):
            time.sleep(0.05)
    else:  # the tracker and both workers exist, none has done anything yet
        while time.time() < deadline and len(_children(proc.pid)) < 3:
            time.sleep(0.01)
        assert not list((out / ".done").glob("0*.json"))
    children = _children(proc.pid)
    assert children
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    t0 = time.time()

    def running(c: int) -> bool:
        try:
            return Path(f"/proc/{c}/stat").read_text().split()[2] not in ("Z", "X")
        except OSError:
            return False

    while time.time() < t0 + 60 and any(running(c) for c in children):
        time.sleep(0.2)
    alive = [c for c in children if running(c)]
    assert not alive, alive


@pytest.mark.parametrize("kind", ["dangling link", "file", "link to a folder"])
def test_refer_overwrite_replaces_whatever_refer_is_only_once_done(kind, fixtures, tmp_path):
    """refer/ a dangling link, a file or a link to a folder elsewhere: refused without
    --overwrite; with it replaced by a real folder (the link's target untouched); and a
    run that fails keeps the old refer/."""
    out = tmp_path / "render"
    shutil.copytree(fixtures["render"], out, symlinks=True)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep.txt").write_text("x")
    if kind == "dangling link":
        (out / "refer").symlink_to(tmp_path / "nowhere")
    elif kind == "file":
        (out / "refer").write_text("not a folder")
    else:
        (out / "refer").symlink_to(elsewhere)
    res = runner.invoke(app, ["refer", str(out)])
    assert res.exit_code == 2 and "--overwrite" in res.output, res.output
    res = runner.invoke(app, ["refer", str(out), "--overwrite"])
    assert res.exit_code == 0, res.output
    assert (out / "refer").is_dir() and not (out / "refer").is_symlink()
    assert (elsewhere / "keep.txt").is_file() and len(list(elsewhere.iterdir())) == 1
    assert not list(out.glob(".tmp-*"))
    before = sorted(p.name for p in (out / "refer").iterdir())
    (out / "train/000000/rgb/000000.png").write_bytes(b"broken")
    res = runner.invoke(app, ["refer", str(out), "--overwrite"])
    assert res.exit_code == 2, res.output
    assert sorted(p.name for p in (out / "refer").iterdir()) == before  # the old one kept
    assert not list(out.glob(".tmp-*"))


def test_staging_left_by_a_killed_run_is_removed_by_the_next_and_a_live_ones_is_not(
        tmp_path):
    from datagen.outdir import staged_folder

    out = tmp_path / "out"
    dead = tmp_path / ".tmp-out-pid999999999-abc123"  # no such process
    live = tmp_path / f".tmp-out-pid{os.getpid()}-xyz"  # a run still writing
    other = tmp_path / ".tmp-out-2-pid999999999-abc"  # the staging of another output, out-2
    for p in (dead, live, other):
        p.mkdir()
    with staged_folder(out) as tmp:
        (tmp / "a").write_text("a")
    assert (out / "a").is_file()
    assert not dead.exists() and live.is_dir() and other.is_dir()


def test_a_capture_camera_must_be_a_pinhole_matrix_and_frame_numbers_unique(tmp_path):
    from datagen.capture.reader import read_capture
    from datagen.errors import InputError

    cap = tmp_path / "cap"
    for sub in ("rgb", "depth"):
        (cap / sub).mkdir(parents=True)
        for i in range(2):
            img = np.zeros((48, 64, 3) if sub == "rgb" else (48, 64), np.uint8 if sub == "rgb"
                           else np.uint16)
            cv2.imwrite(str(cap / sub / f"{i:06d}.png"), img)
    K = [[50.0, 0, 32], [0, 50.0, 24], [0, 0, 1]]

    def camera(**kw: object) -> None:
        (cap / "camera.json").write_text(json.dumps(
            {"K": K, "width": 64, "height": 48, "depth_scale": 0.001, **kw}))

    camera()
    assert len(read_capture(cap)) == 2
    for kw, msg in (({"K": [[50.0, 5, 32], [0, 50.0, 24], [0, 0, 1]]}, "pinhole"),
                    ({"K": [[50.0, 0, 32], [0, 50.0, 24], [0.001, 0, 1]]}, "pinhole"),
                    ({"width": 64.7}, "must be an integer"),
                    ({"height": "48"}, "must be an integer")):
        camera(**kw)
        with pytest.raises(InputError, match=msg):
            read_capture(cap)
    camera()
    shutil.copy(cap / "rgb/000001.png", cap / "rgb/1.png")
    with pytest.raises(InputError, match="two rgb files for frame 1"):
        read_capture(cap)


def test_two_runs_finishing_into_one_output_folder_the_second_is_told(tmp_path):
    from datagen.errors import InputError
    from datagen.outdir import staged_folder

    out = tmp_path / "out"
    with pytest.raises(InputError, match="another run wrote this output folder"):
        with staged_folder(out) as tmp:
            (tmp / "mine").write_text("a")
            out.mkdir()  # the other run finished first
            (out / "theirs").write_text("b")
    assert sorted(p.name for p in out.iterdir()) == ["theirs"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no staging left


def test_refer_refuses_a_support_plane_without_a_normal(fixtures, tmp_path):
    """A label-icp manifest whose support_plane is all zeros would make "up" NaN and drop
    every relation silently: refused in one line."""
    from datagen.errors import InputError
    from datagen.refer.views import world_up

    (tmp_path / "dataset.json").write_text(json.dumps({"support_plane": [0, 0, 0, 0.3]}))
    with pytest.raises(InputError, match="zero normal"):
        world_up(tmp_path)
    (tmp_path / "dataset.json").write_text(json.dumps({"support_plane": [0, 0, "x", 1]}))
    with pytest.raises(InputError, match="4 finite numbers"):
        world_up(tmp_path)
    (tmp_path / "dataset.json").write_text(json.dumps({"support_plane": [0, 0, 2.0, 1]}))
    assert np.allclose(world_up(tmp_path), [0, 0, 1])


#: a dataset_params.py shaped like bop_toolkit's: its own import, the two functions, LM's
#: split paths (which the registration moves to the tree)
TOOLKIT = """from os.path import join

from bop_toolkit_lib import inout


def get_model_params(datasets_path, dataset_name, model_type=None):
    return {"obj_ids": {"lm": list(range(1, 16))}[dataset_name]}


def get_split_params(datasets_path, dataset_name, split, split_type=None):
    if dataset_name != "lm":
        raise ValueError("Unknown BOP dataset.")
    return {"name": dataset_name, "split": split, "scene_ids": list(range(1, 16)),
            "base_path": join(datasets_path, dataset_name),
            "scene_gt_tpath": join(datasets_path, dataset_name, split, "{scene_id:06d}")}
"""


def _toolkit(d: Path, text: str = TOOLKIT) -> Path:
    (d / "tk" / "bop_toolkit_lib").mkdir(parents=True)
    (d / "tk" / "bop_toolkit_lib" / "__init__.py").write_text("")
    (d / "tk" / "bop_toolkit_lib" / "inout.py").write_text("import png  # (pypng)\n")
    (d / "tk" / "bop_toolkit_lib" / "dataset_params.py").write_text(text)
    return d / "tk"


def _answers(tk: Path, datasets: Path, names: list[str]) -> dict[str, list]:
    """What the edited dataset_params.py says of each dataset: its obj_ids (imported as
    the toolkit's scripts do, in a fresh Python)."""
    import subprocess
    import sys

    code = ("import sys, json, types; sys.modules['png'] = types.ModuleType('png'); "
            "from bop_toolkit_lib import dataset_params as d; print(json.dumps({n: "
            "d.get_model_params(sys.argv[1], n)['obj_ids'] for n in sys.argv[2:]}))")
    r = subprocess.run([sys.executable, "-c", code, str(datasets), *names], cwd=tk,
                       capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(tk)})
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.mark.parametrize("case, message", [
    ("object ids not digits", "keyed by object ids"),
    ("camera width a string", "width must be an integer"),
    ("truncated models_info", "invalid JSON"),
    ("a folder name bop_toolkit cannot parse", "lower-case letters and digits"),
    ("a dataset_params.py that does not parse", "does not parse"),
    ("a toolkit folder without dataset_params.py", "no bop_toolkit_lib/dataset_params.py"),
    ("a dataset_params.py that is not UTF-8", "not UTF-8"),
    ("a begin marker alone", "has no end marker"),
    ("a dataset_params.py of x = 1", "does not answer for 'render'"),
    ("a scene folder 1_0", "scene folder '1_0' is not a BOP scene id"),
    ("a scene folder abc", "scene folder 'abc' is not a BOP scene id"),
    ("a tree named lm, a dataset of the toolkit's own", "has a dataset 'lm' of its own"),
])
def test_bop_register_refuses_bad_trees_and_toolkits_in_one_line(case, message, fixtures,
                                                                  tmp_path):
    tree = tmp_path / ("Render_X" if "folder name" in case else
                       "lm" if "named lm" in case else "render")
    shutil.copytree(fixtures["render"], tree, symlinks=True)
    tk = _toolkit(tmp_path, {"does not parse": "x = (\n", "x = 1": "x = 1\n",
                             "marker alone": TOOLKIT + "# >>> datagen bop-register: render\n",
                             }.get(next((k for k in ("does not parse", "x = 1",
                                                     "marker alone") if k in case), ""),
                                   TOOLKIT))
    lib = tk / "bop_toolkit_lib" / "dataset_params.py"
    if "UTF-8" in case:
        lib.write_bytes(TOOLKIT.encode() + b"# caf\xe9\n")
    before = lib.read_bytes()
    if "scene folder" in case:
        (tree / "train/000000").rename(tree / "train" / case.split()[-1])
    if "object ids" in case:
        (tree / "models/models_info.json").write_text('{"a": {"diameter": 1}}')
    elif "camera width" in case:
        cam = json.loads((tree / "camera.json").read_text())
        (tree / "camera.json").write_text(json.dumps({**cam, "width": str(cam["width"])}))
    elif "truncated" in case:
        (tree / "models/models_info.json").write_text('{"101": {"diam')
    elif "without" in case:
        tk = tmp_path / "elsewhere"
        tk.mkdir()
    res = runner.invoke(app, ["bop-register", str(tree), "--toolkit", str(tk)])
    assert res.exit_code == 2 and message in res.output.replace("\n", ""), res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    if "without" not in case:
        assert lib.read_bytes() == before
        assert [p.name for p in lib.parent.iterdir() if p.name.startswith(".")] == []
    res = runner.invoke(app, ["bop-register", str(fixtures["render"]), "--toolkit",
                              str(_toolkit(tmp_path / "ok"))])
    assert res.exit_code == 0, res.output
    text = (tmp_path / "ok/tk/bop_toolkit_lib/dataset_params.py").read_text()
    assert text.count(">>> datagen bop-register: render") == 1
    res = runner.invoke(app, ["bop-register", str(fixtures["render"]), "--toolkit",
                              str(tmp_path / "ok/tk")])  # again: replaced, not doubled
    assert res.exit_code == 0 and (tmp_path / "ok/tk/bop_toolkit_lib/dataset_params.py") \
        .read_text().count(">>> datagen bop-register: render") == 1


@pytest.mark.parametrize("case", ["render and render2", "two blocks of one dataset",
                                  "a linked dataset_params.py"])
def test_bop_register_edits_exactly_its_own_block(case, fixtures, tmp_path):
    """Markers matched whole (registering render2 keeps render's block), every block of the
    dataset replaced by one, the real file edited through a link (the link stays a link),
    and the result imports and answers for every registered dataset."""
    datasets = tmp_path / "bop"
    for name in ("render", "render2"):
        shutil.copytree(fixtures["render"], datasets / name, symlinks=True)
    tk = _toolkit(tmp_path)
    lib = tk / "bop_toolkit_lib" / "dataset_params.py"
    target = tk
    if case == "a linked dataset_params.py":
        real = tmp_path / "real_params.py"
        lib.rename(real)
        lib.symlink_to(real)
    order = ["render2", "render"] if case == "render and render2" else ["render"]
    for name in order:  # (render after render2: its marker is a prefix of render2's)
        res = runner.invoke(app, ["bop-register", str(datasets / name), "--toolkit",
                                  str(target)])
        assert res.exit_code == 0, res.output
    if case == "two blocks of one dataset":
        lib.write_text(lib.read_text() + lib.read_text().split(TOOLKIT)[1])  # a copy
        assert lib.read_text().count(">>> datagen bop-register: render\n") == 0
        assert lib.read_text().count(">>> datagen bop-register: render ") == 2
        res = runner.invoke(app, ["bop-register", str(datasets / "render"), "--toolkit",
                                  str(target)])
        assert res.exit_code == 0, res.output
    text = lib.read_text()
    names = ["render", "render2"] if case == "render and render2" else ["render"]
    for name in names:
        assert text.count(f">>> datagen bop-register: {name} ") == 1, text
    ids = json.loads((datasets / "render/models/models_info.json").read_text())
    assert _answers(tk, datasets, names) == {n: sorted(map(int, ids)) for n in names}
    if case == "a linked dataset_params.py":
        assert lib.is_symlink() and lib.resolve() == tmp_path / "real_params.py"


@pytest.mark.parametrize("cmd", ["sample-dataset", "report", "bake-textures", "templates"])
def test_an_out_that_links_to_an_empty_folder_is_written_there(cmd, fixtures, tmp_path):
    """A new --out that is a link to an empty folder (on a larger disk, say): the output is
    written in that folder and the link stays (as render and demo do), not refused after all
    the work as if another run had written there."""
    for name in ("render", "ycbv", "coco"):
        shutil.copytree(fixtures[name], tmp_path / name, symlinks=True)
    (tmp_path / "disk").mkdir()
    out = tmp_path / "out"
    out.symlink_to(tmp_path / "disk")
    args = {"sample-dataset": ["sample-dataset", str(out), "--scenes", "1", "--frames", "1"],
            "report": ["report", str(tmp_path / "render"), "--out", str(out)],
            "bake-textures": _bake(tmp_path / "ycbv", out)[:-1],
            "templates": ["templates", str(tmp_path / "coco/annotations.json"), "--out",
                          str(out)]}[cmd]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert out.is_symlink() and out.resolve() == tmp_path / "disk"
    assert any((tmp_path / "disk").iterdir())
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_templates_refuses_a_full_out_before_it_warns_and_overwrites_only_its_own(
        fixtures, tmp_path, caplog):
    (tmp_path / "out").mkdir()
    (tmp_path / "out/x").write_text("")
    args = ["templates", str(fixtures["coco"] / "annotations.json"), "--shots", "50",
            "--out", str(tmp_path / "out")]
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and "not empty" in res.output, res.output
    assert "--overwrite" in res.output and "--shots" not in caplog.text + res.output
    res = runner.invoke(app, [*args, "--overwrite"])  # not a folder templates wrote
    assert res.exit_code == 2 and "replaces only a folder datagen wrote" in res.output
    (tmp_path / "out/x").unlink()
    assert runner.invoke(app, args).exit_code == 0
    res = runner.invoke(app, [*args, "--overwrite"])  # its own: replaced
    assert res.exit_code == 0, res.output
    assert (tmp_path / "out/templates.json").is_file()


@pytest.mark.parametrize("cmd", ["demo", "sample-dataset", "show"])
def test_a_path_too_long_for_the_file_system_is_one_line(cmd, fixtures, tmp_path):
    long = str(tmp_path / ("a" * 300))
    args = {"demo": ["demo", "--out", long], "sample-dataset": ["sample-dataset", long],
            "show": ["show", str(fixtures["render"]), "--out", long + ".png"]}[cmd]
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and "cannot be used as a path" in res.output, res.output
    assert list(tmp_path.iterdir()) == []


def test_bop_register_names_a_linked_tree_by_the_link_and_writes_nothing_else(fixtures,
                                                                             tmp_path):
    """bop_datasets/ of links to trees kept elsewhere (as BOP users keep them): the tree is
    registered by the name it has there, the name bop_toolkit's scripts are given; the check
    import leaves no __pycache__ in the toolkit."""
    shutil.copytree(fixtures["render"], tmp_path / "render", symlinks=True)
    (tmp_path / "bop").mkdir()
    (tmp_path / "bop" / "myset").symlink_to(tmp_path / "render")
    tk = _toolkit(tmp_path)
    res = runner.invoke(app, ["bop-register", str(tmp_path / "bop" / "myset"), "--toolkit",
                              str(tk)])
    assert res.exit_code == 0 and "'myset'" in res.output, res.output
    ids = json.loads((tmp_path / "render/models/models_info.json").read_text())
    assert _answers(tk, tmp_path / "bop", ["myset"]) == {"myset": sorted(map(int, ids))}
    assert ">>> datagen bop-register: render " not in (
        tk / "bop_toolkit_lib/dataset_params.py").read_text()


def test_bop_register_check_writes_no_bytecode_into_the_toolkit(fixtures, tmp_path):
    tk = _toolkit(tmp_path)
    res = runner.invoke(app, ["bop-register", str(fixtures["render"]), "--toolkit", str(tk)])
    assert res.exit_code == 0, res.output
    assert not list(tk.rglob("__pycache__"))


def _register_at_once(tree: str, tk: str, barrier) -> None:  # noqa: ANN001 - a Barrier
    from datagen.io.bop_register import register

    barrier.wait()
    register(Path(tree), Path(tk))


def test_two_bop_registrations_at_once_both_land(fixtures, tmp_path):
    """Two runs registering two datasets into one toolkit at the same moment, four times:
    both blocks are there every time (a lock around the read-modify-write)."""
    import multiprocessing as mp

    datasets = tmp_path / "bop"
    for name in ("render", "render2"):
        shutil.copytree(fixtures["render"], datasets / name, symlinks=True)
    ctx = mp.get_context("fork")
    for k in range(4):
        tk = _toolkit(tmp_path / str(k))
        barrier = ctx.Barrier(2)
        procs = [ctx.Process(target=_register_at_once,
                             args=(str(datasets / n), str(tk), barrier))
                 for n in ("render", "render2")]
        for p in procs:
            p.start()
        for p in procs:
            p.join(60)
        assert [p.exitcode for p in procs] == [0, 0]
        text = (tk / "bop_toolkit_lib/dataset_params.py").read_text()
        assert [text.count(f">>> datagen bop-register: {n} ") for n in ("render", "render2")
                ] == [1, 1], f"round {k}"


@pytest.mark.parametrize("targets, message", [
    ('[{"scene_id": 0, "im_id": 0, "obj_id": 101, "inst_count": true}]', "inst_count"),
    ('[{"scene_id": 0', "invalid JSON"),
    ('{"a": 1}', "expected a list"),
    ('["x"]', "needs scene_id"),
])
def test_eval_poses_bop_refuses_broken_test_targets(targets, message, fixtures, tmp_path):
    tree = tmp_path / "render"
    shutil.copytree(fixtures["render"], tree, symlinks=True)
    (tree / "test_targets_bop19.json").write_text(targets)
    res = runner.invoke(app, ["eval", "poses", str(tree), _preds(tmp_path, np.eye(4).tolist()),
                              "--bop"])
    assert res.exit_code == 2 and message in res.output, res.output


# -- third pass: the environment, links, failing early, Ctrl-C ------------------------------
def test_the_cache_folder_from_the_environment(tmp_path, monkeypatch):
    """DATAGEN_CACHE= (empty) is unset, not the working folder; a DATAGEN_CACHE that is a
    file is refused in one line (exit 2), before anything is written."""
    from datagen.paths import cache_dir

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("DATAGEN_CACHE", "")
    monkeypatch.setenv("XDG_CACHE_HOME", "")
    assert cache_dir() == Path.home() / ".cache" / "datagen"
    (tmp_path / "file").write_text("x")
    res = runner.invoke(app, _render(tmp_path), env={"DATAGEN_CACHE": str(tmp_path / "file")})
    assert res.exit_code == 2 and "is a file" in res.output, res.output
    assert not (tmp_path / "out").exists()


def test_a_cache_that_is_a_file_is_refused_before_any_work(tmp_path, monkeypatch, caplog):
    """Refused before the command starts (no renderer probed, nothing logged first)."""
    import datagen.jobs.demo

    def no_work(*a: object, **k: object) -> None:
        raise AssertionError("the run started")

    monkeypatch.setattr(datagen.jobs.demo, "run_demo", no_work)
    (tmp_path / "file").write_text("x")
    res = runner.invoke(app, ["demo", "--out", str(tmp_path / "out")],
                        env={"DATAGEN_CACHE": str(tmp_path / "file")})
    assert res.exit_code == 2 and "is a file" in res.output, res.output
    assert caplog.records == []


def test_transmixup_reads_a_coco_folder_reached_through_a_link(fixtures, tmp_path):
    """The COCO file and its images reached through a linked folder: the shots' file names
    come out relative to the image root as they would without the link."""
    from datagen.jobs.transmixup import run_transmixup
    from datagen.transmixup.mix import MixConfig

    (tmp_path / "data").symlink_to(fixtures["coco"])
    man = run_transmixup(MixConfig(coco=str(tmp_path / "data/annotations.json"), shots=2,
                                   num_images=2), tmp_path / "out", 0)
    direct = run_transmixup(MixConfig(coco=str(fixtures["coco"] / "annotations.json"), shots=2,
                                      num_images=2), tmp_path / "out2", 0)
    assert man["shots"] == direct["shots"] and man["shots"][0]["file_name"].startswith("images")


def test_label_icp_refuses_an_unwritable_out_before_any_work(fixtures, tmp_path, monkeypatch):
    """An --out that cannot be written is refused before the capture is fused (which takes
    seconds to minutes), in one line."""
    import datagen.jobs.label_icp as job

    def no_fusion(*a: object, **k: object) -> None:
        raise AssertionError("fused before refusing --out")

    monkeypatch.setattr(job, "fuse", no_fusion)
    monkeypatch.setattr(job, "estimate_trajectory", no_fusion)
    ds = tmp_path / "ycbv"
    shutil.copytree(fixtures["ycbv"], ds)
    # /sys refuses new files even to root (a read-only disk, as a full one, is the same)
    res = runner.invoke(app, ["label-icp", str(ds / "data/0000"), "--objects", "mallet",
                              "--out", "/sys/datagen-cannot-write-here"])
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert res.exit_code == 2 and "cannot be written" in res.output, res.output


@pytest.mark.parametrize("out", ["a file", "a non-empty folder"])
def test_transmixup_refuses_before_it_warns(out, fixtures, tmp_path, caplog):
    """A refused --out is the only thing said: no --shots warning before it."""
    import logging

    if out == "a file":
        (tmp_path / "out").write_text("a file")
    else:
        _keep(tmp_path / "out")
    with caplog.at_level(logging.WARNING):
        res = runner.invoke(app, ["transmixup", str(fixtures["coco"] / "annotations.json"),
                                  "--shots", "99", "--out", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    assert "--out is a file" in res.output or "not empty" in res.output, res.output
    assert not [r for r in caplog.records if "--shots" in r.getMessage()]


def _no_context(config, out):
    return None


def _swallowing_item(ctx, index, streams):
    """Item 1 gets a Ctrl-C that a library swallows (as a destructor or a C callback does:
    "Exception ignored in ...")."""
    import os
    import signal

    if index == 1:
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):  # the handler runs at the next bytecode
                pass
        except KeyboardInterrupt:
            pass
    return {"index": index}


def test_a_swallowed_ctrl_c_still_ends_the_run_after_that_item(tmp_path):
    """The runner remembers Ctrl-C: one that code under an item swallowed ends the run
    when that item is done, and the items after it are not run (a render once finished all
    its scenes with exit 0 after a Ctrl-C)."""
    from datagen.run.job import Job
    from datagen.run.runner import done_indices, make_backend, run_job

    job = Job("swallow", tmp_path / "out", 0, 5, {"k": 1}, _no_context, _swallowing_item)
    with pytest.raises(KeyboardInterrupt):
        with run_job(job, make_backend("local", 1)):
            pass
    assert done_indices(job.out) == {0, 1}


def test_ctrl_c_exits_130_with_one_line_saying_how_to_resume(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "ds"
    args = [sys.executable, "-m", "datagen", "render", "--out", str(out), "--scenes", "40",
            "--views", "1", "--resolution", "80x60"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not list((out / ".done").glob("0*.json")):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    last = err.strip().splitlines()[-1]
    assert last.startswith("aborted:") and "--resume" in last, err[-2000:]
    res = subprocess.run([*args, "--resume"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]


def test_specs_check_keeps_the_table_on_stdout_and_says_what_failed_on_stderr(tmp_path):
    specs = tmp_path / "specs"
    shutil.copytree(Path(__file__).resolve().parent.parent / "part_specs", specs)
    (specs / "mallet.yaml").write_text("name: mallet\n")
    res = CliRunner().invoke(app, ["specs", "check", str(specs)])
    assert res.exit_code == 2
    assert "mallet.yaml" in res.stdout and "part specs in" in res.stdout
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "mallet.yaml" in lines[0] \
        and "1 of" in lines[0], res.stderr


def test_ctrl_c_before_the_output_folder_exists_says_nothing_was_written(tmp_path,
                                                                         monkeypatch):
    """A run stopped before it made --out (loading its inputs) has kept nothing: its line
    says so rather than pointing at --resume."""
    import datagen.jobs.render as job

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(job, "run_render", interrupted)
    res = CliRunner().invoke(app, ["render", "--out", str(tmp_path / "ds")])
    assert res.exit_code == 130
    assert res.stderr.strip().splitlines() == [
        "aborted: nothing was written (a partial output is never left behind)"]
    (tmp_path / "ds").mkdir()  # a run that got as far as its folder keeps what finished
    res = CliRunner().invoke(app, ["render", "--out", str(tmp_path / "ds")])
    assert res.exit_code == 130 and "--resume" in res.stderr


def test_eval_masks_scores_a_result_without_a_score_as_one(fixtures, tmp_path):
    """A COCO result without `score` is scored 1.0, as the semantic maps read it: it had
    reached pycocotools' loadRes, a KeyError traceback. The true masks so given score AP 1."""
    gt = json.loads((fixtures["render"] / "coco/objects.json").read_text())
    pred = tmp_path / "pred.json"
    pred.write_text(json.dumps([{k: a[k] for k in ("image_id", "category_id", "segmentation")}
                                for a in gt["annotations"]]))
    res = runner.invoke(app, ["eval", "masks", str(fixtures["render"]), str(pred), "--out",
                              str(tmp_path / "report.json")])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "report.json").read_text())["masks"]["instance"]["ap"] == 1.0


def test_an_error_raised_while_a_ctrl_c_was_handled_is_the_abort_line(tmp_path, monkeypatch):
    """pycocotools, interrupted while decoding, raised `TypeError: __array__() got an
    unexpected keyword argument 'copy'` from the KeyboardInterrupt: a traceback, exit 1.
    Any error whose chain holds a KeyboardInterrupt is the abort line and 130; others are
    not hidden."""
    import datagen.jobs.render as job

    def interrupted(*args, **kwargs):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise TypeError("__array__() got an unexpected keyword argument 'copy'") from None

    monkeypatch.setattr(job, "run_render", interrupted)
    res = CliRunner().invoke(app, ["render", "--out", str(tmp_path / "ds")])
    assert res.exit_code == 130, res.output
    assert res.stderr.strip().splitlines() == [
        "aborted: nothing was written (a partial output is never left behind)"]

    def broken(*args, **kwargs):
        raise TypeError("a bug")

    monkeypatch.setattr(job, "run_render", broken)
    res = CliRunner().invoke(app, ["render", "--out", str(tmp_path / "ds")])
    assert isinstance(res.exception, TypeError)
