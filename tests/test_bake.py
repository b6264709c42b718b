"""bake-textures: a textured box drawn from known poses, its texture removed, baked back;
occlusion, highlights and misregistered frames; the files loadable; hostile input."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import cv2
import numpy as np
import pytest
from bake_scene import (
    Body,
    box_with_uv,
    draw,
    ring,
    texture,
    write_obj,
    write_scene,
)
from helpers import tree_digest
from typer.testing import CliRunner

from datagen.bake.uvmap import sample_texture
from datagen.cli import app

RES = 256


@pytest.fixture(scope="module")
def box() -> Body:
    V, F, uv = box_with_uv()
    return Body(V, F, uv, texture(), T=ring(8))


def _scene(tmp: Path, bodies: list[Body], frames=None, **kw) -> tuple[Path, Path]:
    drawn = frames if frames is not None else [draw(bodies, f) for f in range(len(bodies[0].T))]
    sd = write_scene(tmp / "data", bodies, drawn, **kw)
    models = tmp / "models"
    for g, b in enumerate(bodies):
        write_obj(models / f"obj_{g + 1:06d}.obj", b.V, b.F, b.uv)
    return sd, models


def _bake(sd: Path, models: Path, out: Path, *extra: str) -> dict:
    r = CliRunner().invoke(app, ["bake-textures", str(sd), "--models", str(models), "--out",
                                 str(out), "--resolution", str(RES), *extra])
    assert r.exit_code == 0, r.output
    return json.loads((out / "dataset.json").read_text())


def _baked(out: Path, stem: str = "obj_000001") -> tuple[np.ndarray, np.ndarray]:
    tex = cv2.imread(str(out / f"{stem}.png"))[..., ::-1]
    obs = cv2.imread(str(out / f"{stem}_observed.png"), cv2.IMREAD_UNCHANGED)
    return tex, obs


def _texel_uv(res: int) -> np.ndarray:
    r, c = np.mgrid[0:res, 0:res]
    return np.stack([(c.ravel() + 0.5) / res, 1 - (r.ravel() + 0.5) / res], 1)


def _inside_cells(res: int, shrink: float = 0.06) -> np.ndarray:
    """Texels well inside the box's six UV cells (away from chart borders)."""
    uv = _texel_uv(res)
    cu, cv_ = (uv[:, 0] * 3) % 1, (uv[:, 1] * 2) % 1
    return ((cu > shrink) & (cu < 1 - shrink) & (cv_ > shrink) & (cv_ < 1 - shrink)) \
        .reshape(res, res)


def test_baked_box_matches_its_texture_where_seen(tmp_path, box):
    sd, models = _scene(tmp_path, [box])
    man = _bake(sd, models, tmp_path / "out")
    tex, obs = _baked(tmp_path / "out")
    assert tex.shape == (RES, RES, 3) and obs.shape == (RES, RES)
    truth = sample_texture(box.tex, _texel_uv(RES)).reshape(RES, RES, 3).astype(float)
    seen = (obs == 255) & _inside_cells(RES)
    err = np.abs(tex.astype(float) - truth).max(axis=2)[seen]
    # the five faces the ring sees (the bottom is never seen): 1 texel ~ 1 image pixel here
    assert seen.sum() > 0.6 * _inside_cells(RES).sum()
    assert np.median(err) <= 5.0 and np.percentile(err, 95) <= 14.0, \
        (np.median(err), np.percentile(err, 95))
    o = man["objects"]["obj_000001"]
    assert 0.6 <= o["observed_share"] <= 0.8  # 5 faces of 6 by area: 79 %, less the rims
    assert o["frames_used"] == 8 and o["uv"] == "mesh"
    # the unseen bottom (z = -half: cell 5) is filled, never black, and marked unobserved
    bottom = _inside_cells(RES) & (np.arange(RES)[None, :] >= 2 * RES / 3) & \
        (np.arange(RES)[:, None] < RES / 2)
    assert (obs[bottom] == 0).all() and tex[bottom].min() > 20


def test_one_texel_off_is_caught(tmp_path, box):
    """The same comparison as above against the texture shifted by one baked texel along u
    (one image pixel here): the baked texture is registered to the texel centres."""
    sd, models = _scene(tmp_path, [box])
    _bake(sd, models, tmp_path / "out")
    tex, obs = _baked(tmp_path / "out")
    uv = _texel_uv(RES)
    uv[:, 0] += 1.0 / RES  # one texel of the baked texture: two of the source
    wrong = sample_texture(box.tex, uv).reshape(RES, RES, 3).astype(float)
    right = sample_texture(box.tex, _texel_uv(RES)).reshape(RES, RES, 3).astype(float)
    seen = (obs == 255) & _inside_cells(RES)
    e_right = np.abs(tex - right).max(2)[seen].mean()
    e_wrong = np.abs(tex - wrong).max(2)[seen].mean()
    assert e_right < 0.6 * e_wrong, (e_right, e_wrong)


def _occluder(box: Body, frame_T: np.ndarray) -> Body:
    """A green 1.5 cm plate 20 cm in front of the camera of `frame_T`, on its axis: it
    hides a patch of the box about 3 cm across."""
    from bake_scene import box_with_uv as _b

    V, F, _ = _b()
    V = V * np.array([0.0075 / 0.05, 0.0075 / 0.04, 0.002 / 0.03])
    T_obj_cam = np.linalg.inv(frame_T)
    cam = T_obj_cam[:3, 3]
    at = cam * (1 - 0.2 / np.linalg.norm(cam))  # 20 cm from the camera, on its axis
    T_cam_occ = frame_T @ np.block([[np.eye(3), at[:, None]], [np.zeros((1, 3)), 1]])
    return Body(V, F, None, None, (0, 220, 0), [T_cam_occ])


@pytest.mark.parametrize("modelled", [True, False])
def test_an_occluded_texel_gets_nothing_from_that_frame(tmp_path, box, modelled):
    """Frame 0 has a plate in front of the box: modelled (in scene_gt), or not (only the
    measured depth shows it; no visible masks). No sample of frame 0 may come from a texel
    behind the plate, and the box's own texels around it are still sampled."""
    from datagen.bake.baker import BakeConfig, gather, prepare
    from datagen.bake.models import load_model
    from datagen.bake.sources import open_source, pick

    one = Body(box.V, box.F, box.uv, box.tex, T=box.T[:1])
    occ = _occluder(box, box.T[0])
    drawn = [draw([one, occ], 0)]
    sd, models = _scene(tmp_path, [one, occ], frames=drawn,
                        gt_bodies=None if modelled else [0], masks=modelled)
    src = open_source(sd)
    frames = [src.read(r) for _, r in pick(src, [1])]
    cfg = BakeConfig(RES)
    m = {k: load_model(models, src.names[k], None) for k in frames[0].objects}
    t = {"1": prepare(m["1"], cfg)}
    gather(frames, lambda i: frames[i].read_rgb(), m, t, cfg)
    s = t["1"].samples[0]
    P = t["1"].surface.points[s.texel].astype(float) @ box.T[0][:3, :3].T + box.T[0][:3, 3]
    u = np.rint(P[:, 0] / P[:, 2] * 300 + 160).astype(int)
    v = np.rint(P[:, 1] / P[:, 2] * 300 + 120).astype(int)
    behind = cv2.dilate((drawn[0].ids == 1).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert len(s.texel) > 2000
    assert not behind[v, u].any()
    # samples come from all around the plate's shadow on the box (not a vacuous test)
    ring_px = (cv2.dilate(behind.astype(np.uint8), np.ones((15, 15), np.uint8)) > 0) & ~behind
    assert ring_px[v, u].sum() > 50
    assert not (np.abs(s.rgb - [0, 220, 0]).max(1) < 30).any()  # no green painted on


def test_a_highlight_or_a_misregistered_frame_does_not_win(tmp_path, box):
    """Eight views; in one a white highlight covers the middle of the box, in another the
    pose is 1 cm off. The bake matches the texture, and the highlight changes it nowhere
    (against the same bake without it: a mean would be 20-40 levels off under the blob)."""
    drawn = [draw([box], f) for f in range(len(box.T))]
    plain = [d.rgb.copy() for d in drawn]
    m = drawn[2].ids == 0
    ys, xs = np.nonzero(m)
    blob = np.zeros(m.shape, np.float32)
    cv2.circle(blob, (int(xs.mean()), int(ys.mean())), 30, 1.0, -1)
    blob = cv2.GaussianBlur(blob, (0, 0), 6) * m
    drawn[2].rgb = np.clip(plain[2] + blob[..., None] * 255, 0, 255).astype(np.uint8)
    off = Body(box.V, box.F, box.uv, box.tex, T=[T.copy() for T in box.T])
    off.T[5][:3, 3] += [0.01, 0, 0]  # frame 6's pose says 1 cm left of where it was drawn
    sd, models = _scene(tmp_path / "a", [off], frames=drawn)
    _bake(sd, models, tmp_path / "out")
    tex, obs = _baked(tmp_path / "out")
    truth = sample_texture(box.tex, _texel_uv(RES)).reshape(RES, RES, 3).astype(float)
    seen = (obs == 255) & _inside_cells(RES)
    err = np.abs(tex.astype(float) - truth).max(axis=2)
    assert np.median(err[seen]) <= 5.0 and np.percentile(err[seen], 95) <= 14.0
    man = json.loads((tmp_path / "out" / "dataset.json").read_text())
    assert 6 in man["objects"]["obj_000001"]["frames_dropped"]
    drawn[2].rgb = plain[2]
    sd, models = _scene(tmp_path / "b", [off], frames=drawn)
    _bake(sd, models, tmp_path / "ref")
    ref, _ = _baked(tmp_path / "ref")
    d = np.abs(tex.astype(float) - ref).max(axis=2)[seen]
    # (the blob covers ~10 % of the seen texels: a mean over the views would move them all)
    assert np.percentile(d, 99) <= 8.0 and (d > 12).mean() < 0.005, np.percentile(d, [99, 100])


def test_baked_model_loads_in_trimesh_pybullet_and_specs(tmp_path, box, caplog):
    import trimesh

    from datagen.scene.looks import part_meshes
    from datagen.specs.load import load_object, warn_untextured

    sd, models = _scene(tmp_path, [box])
    _bake(sd, models, tmp_path / "out", "--frames", "1-4")
    p = tmp_path / "out" / "obj_000001.obj"
    m = trimesh.load(str(p), force="mesh", process=False)
    assert m.visual.material.image is not None and m.visual.uv.shape == (len(m.vertices), 2)
    assert "map_Kd obj_000001.png" in (tmp_path / "out" / "obj_000001.mtl").read_text()
    import pybullet as pb

    cid = pb.connect(pb.DIRECT)
    try:
        vis = pb.createVisualShape(pb.GEOM_MESH, fileName=str(p), physicsClientId=cid)
        assert vis >= 0
        assert pb.loadTexture(str(p.with_suffix(".png")), physicsClientId=cid) >= 0
    finally:
        pb.disconnect(cid)
    spec = tmp_path / "box.yaml"
    for mesh, state in ((p, "image"), (models / "obj_000001.obj", "none")):
        spec.write_text(f"name: box\nid: 1\nmesh: {mesh}\nmaterial: {{color: [0.5, 0.5, 0.5]}}\n"
                        "parts:\n  - {name: all, id: 1, affordance: grasp, select: rest}\n")
        model = load_object(spec)
        assert model.texture == state
        caplog.clear()
        with caplog.at_level(logging.WARNING):
            warn_untextured([model])
        assert (str(mesh) in caplog.text) == (state != "image")
        if state == "image":  # render draws it with the baked image
            assert part_meshes(model)[0].image.shape == (RES, RES, 3)


def test_ycbv_model_with_missing_texture_is_told(ycbv_models, caplog):
    from datagen.io.dataset import specs_info
    from datagen.paths import specs_dir
    from datagen.specs.load import load_named, warn_untextured

    m = load_named(specs_dir(), ["003_cracker_box"], [ycbv_models])["003_cracker_box"]
    with caplog.at_level(logging.WARNING):
        warn_untextured([m])
    assert "texture image is missing" in caplog.text and "textured_simple.obj" in caplog.text
    assert len(caplog.records) == 1
    assert specs_info([m])["003_cracker_box"]["textured"] is False


# -- hostile input: one line, exit 2, nothing written, the inputs untouched ---------------------

def _refused(args: list[str], out: Path, *inputs: Path) -> str:
    before = {p: tree_digest(p) for p in inputs}
    r = CliRunner().invoke(app, ["bake-textures", *args])
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), r.output
    assert not out.exists() or not any(out.iterdir())
    assert {p: tree_digest(p) for p in inputs} == before
    return lines[0]


@pytest.fixture()
def small(tmp_path, box) -> tuple[Path, Path, Path]:
    two = Body(box.V, box.F, box.uv, box.tex, T=box.T[:2])
    sd, models = _scene(tmp_path, [two])
    return sd, models, tmp_path / "out"


def _edit_gt(sd: Path, fn) -> None:  # noqa: ANN001
    gt = json.loads((sd / "scene_gt.json").read_text())
    fn(gt)
    (sd / "scene_gt.json").write_text(json.dumps(gt))


@pytest.mark.parametrize("bad", ["strings", "nan", "no_poses"])
def test_bad_poses_are_refused(small, bad):
    sd, models, out = small

    def edit(gt: dict) -> None:
        if bad == "strings":
            gt["2"][0]["cam_t_m2c"] = ["a", "b", "c"]
        elif bad == "nan":
            gt["2"][0]["cam_R_m2c"][0] = float("nan")
        else:
            gt["2"] = []

    _edit_gt(sd, edit)
    line = _refused([str(sd), "--models", str(models), "--out", str(out), "--resolution", "64"],
                    out, sd, models)
    assert "scene_gt.json" in line or "000002" in line or "frame 2" in line


def test_mismatched_image_sizes_are_refused(small):
    sd, models, out = small
    cv2.imwrite(str(sd / "depth" / "000002.png"), np.zeros((10, 10), np.uint16))
    line = _refused([str(sd), "--models", str(models), "--out", str(out), "--resolution", "64"],
                    out, sd, models)
    assert "000002.png" in line


@pytest.mark.parametrize("res", ["0", "1000000000", "1e9", "-5"])
def test_resolution_out_of_range_is_refused(small, res):
    sd, models, out = small
    _refused([str(sd), "--models", str(models), "--out", str(out), "--resolution", res],
             out, sd, models)


@pytest.mark.parametrize("where", ["models", "source", "inside_models", "frames"])
def test_out_onto_inputs_or_missing_frames_is_refused(small, where):
    sd, models, out = small
    target = {"models": models, "source": sd, "inside_models": models / "baked",
              "frames": out}[where]
    extra = ["--frames", "7-9"] if where == "frames" else []
    _refused([str(sd), "--models", str(models), "--out", str(target), *extra], out, sd, models)


def test_real_clip_print_lines_up_on_a_held_out_frame(shared_data, tmp_path):
    """The cracker box of the real clip 0001, baked from frames 1-4 at 512², drawn at frame
    15's GT pose: its printed detail (band-pass) correlates with the real frame's."""
    from datagen.bake.models import load_model
    from datagen.bake.sheet import draw
    from datagen.bake.sources import open_source, pick

    clip = shared_data / "ycbv_real" / "data" / "0001"
    out = tmp_path / "baked"
    r = CliRunner().invoke(app, ["bake-textures", str(clip), "--models",
                                 str(clip.parents[1] / "models"), "--out", str(out),
                                 "--frames", "1-4", "--objects", "003_cracker_box",
                                 "--resolution", "512"])
    assert r.exit_code == 0, r.output
    assert "003_cracker_box" in r.output and (out / "contact_sheet.png").is_file()
    man = json.loads((out / "dataset.json").read_text())
    assert man["objects"]["003_cracker_box"]["observed_share"] > 0.25
    assert not (out / "002_master_chef_can").exists()
    src = open_source(clip)
    fr = src.read(pick(src, [15])[0][1])
    k = fr.objects.index("003_cracker_box")
    from datagen.bake.baker import Baked
    from datagen.bake.uvmap import uv_mesh

    m = load_model(out, "003_cracker_box", None)
    um = uv_mesh(m.vertices, m.faces, m.uv, 512)
    tex = cv2.imread(str(out / "003_cracker_box" / "textured_simple.png"))[..., ::-1]
    pic = draw(fr, {}, {"003_cracker_box": Baked(m, um, tex, np.ones((512, 512), bool), {})})
    mask = cv2.erode((fr.visible[k] & pic.any(2)).astype(np.uint8), np.ones((9, 9))) > 0

    def band(img: np.ndarray) -> np.ndarray:
        g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32)
        return cv2.GaussianBlur(g, (0, 0), 1.5) - cv2.GaussianBlur(g, (0, 0), 6)

    real = fr.read_rgb()
    both = np.where(fr.visible[k][..., None], pic, real)
    c = np.corrcoef(band(real)[mask], band(both)[mask])[0, 1]
    assert mask.sum() > 5000 and c > 0.6, (mask.sum(), c)
