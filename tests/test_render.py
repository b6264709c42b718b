"""`datagen render`: physics scenes, PR/DR, labels against geometry, USD, determinism."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pytest
from helpers import tree_digest
from typer.testing import CliRunner

from datagen.cli import app
from datagen.geometry.camera import pixel_rays
from datagen.jobs.render import run_render
from datagen.jobs.validate import validate
from datagen.masks import decode_segmentation
from datagen.run.seeds import Streams
from datagen.scene import depth_noise
from datagen.scene.config import RenderConfig
from datagen.specs.load import load_object

runner = CliRunner()
SMALL = dict(scenes=2, views=2, width=320, height=240, objects_per_scene=(3, 4))


@pytest.fixture(scope="module")
def rendered(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("render") / "ds"
    run_render(RenderConfig(**SMALL, formats=["coco", "bop", "usd"]), out, seed=7)
    return out


def load(out: Path, name: str) -> dict:
    return json.loads((out / name).read_text())


def test_styles_alternate_and_manifest_reports_distributions(rendered):
    man = load(rendered, "dataset.json")
    sc = man["scenes"]
    assert [s["style"] for s in sc["scenes"]] == ["pr", "dr"]
    assert [s["seed"] for s in sc["scenes"]] == [[7, 0], [7, 1]]
    assert sc["camera"]["pitch_deg"]["n"] == 4
    lo, hi = RenderConfig().camera.pitch_deg
    assert lo <= sc["camera"]["pitch_deg"]["min"] <= sc["camera"]["pitch_deg"]["max"] <= hi
    assert sc["visib_fract"]["n"] >= 6


def test_objects_are_at_rest_on_the_support(rendered):
    man = load(rendered, "dataset.json")
    for s in man["scenes"]["scenes"]:
        assert s["physics"]["rest_motion_m"] < 1e-3
        assert s["physics"]["rest_rotation_deg"] < 0.5


def test_objects_rest_on_the_table_without_a_gap(repo):
    """pybullet's 1 mm collision margin used to keep every object 1 mm above the table (2 mm
    between stacked ones); the margin is 0.05 mm now: lowest points within 0.2 mm."""
    from datagen.scene.physics import Physics, Support
    from datagen.scene.world import load_models

    cfg = RenderConfig()
    models = load_models(cfg)
    ms = [models[n] for n in cfg.objects]
    ph = Physics(Support())
    gaps = []
    for seed in range(3):
        drop = ph.drop(ms, np.random.default_rng(seed))
        for m, T in zip(ms, drop.poses, strict=True):
            low = float((m.mesh.vertices @ T[:3, :3].T + T[:3, 3])[:, 2].min())
            if low < 0.003:  # on the table, not on another object
                gaps.append(low)
    ph.close()
    assert len(gaps) >= 10 and max(gaps) < 2e-4, np.round(np.array(gaps) * 1000, 3)


def test_depth_inside_masks_is_in_front_of_the_support(rendered):
    cam = load(rendered, "train_pbr/000000/scene_camera.json")
    for im, c in cam.items():
        K = np.reshape(c["cam_K"], (3, 3))
        R, t = np.reshape(c["cam_R_w2c"], (3, 3)), np.asarray(c["cam_t_w2c"]) / 1000.0
        depth = cv2.imread(str(rendered / f"train_pbr/000000/depth/{int(im):06d}.png"), -1) * 1e-4
        h, w = depth.shape
        # depth of the support plane z = 0 along every pixel ray (world frame)
        rays_cam = pixel_rays(K, w, h)
        rays_world = rays_cam @ R  # R_w2c^T applied to each ray
        centre = -R.T @ t
        z_plane = -centre[2] / rays_world[..., 2]  # ray parameter = z-depth (rays have z = 1)
        part = cv2.imread(str(rendered / f"train_pbr/000000/part_label/{int(im):06d}.png"), -1)
        on = part > 0
        assert on.sum() > 500
        assert (depth[on] <= z_plane[on] + 1e-3).all()


def test_projected_mesh_reproduces_the_amodal_mask(rendered, repo):
    gt = load(rendered, "train_pbr/000001/scene_gt.json")
    cam = load(rendered, "train_pbr/000001/scene_camera.json")
    checked = 0
    for im, insts in gt.items():
        K = np.reshape(cam[im]["cam_K"], (3, 3))
        for k, g in enumerate(insts):
            name = {101: "mallet", 102: "spatula", 103: "wooden_spoon", 104: "screwdriver",
                    105: "garden_shovel"}[g["obj_id"]]
            m = load_object(repo / "part_specs" / f"{name}.yaml")
            R, t = np.reshape(g["cam_R_m2c"], (3, 3)), np.asarray(g["cam_t_m2c"]) / 1000.0
            v = m.mesh.vertices @ R.T + t
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)),
                                o3d.core.Tensor(m.mesh.faces.astype(np.uint32)))
            amodal = cv2.imread(str(rendered / f"train_pbr/000001/mask/{int(im):06d}_{k:06d}.png"),
                                -1) > 0
            h, w = amodal.shape
            d = pixel_rays(K, w, h).reshape(-1, 3)
            hit = scene.cast_rays(o3d.core.Tensor(
                np.concatenate([np.zeros_like(d), d], 1).astype(np.float32)))
            proj = np.isfinite(hit["t_hit"].numpy()).reshape(h, w)
            if proj.sum() < 50:
                continue
            iou = (proj & amodal).sum() / (proj | amodal).sum()
            assert iou >= 0.98, (im, k, iou)
            checked += 1
    assert checked >= 4


def test_instance_mask_is_the_union_of_its_parts(rendered):
    objs, parts = load(rendered, "coco/objects.json"), load(rendered, "coco/parts.json")
    for o in objs["annotations"][:10]:
        h, w = o["segmentation"]["size"]
        om = decode_segmentation(o["segmentation"], h, w)
        pm = [decode_segmentation(p["segmentation"], h, w) for p in parts["annotations"]
              if p["object_ann_id"] == o["id"]]
        assert (np.logical_or.reduce(pm) == om).all()


def test_usd_stages_pass_every_usd_core_validator(rendered):
    from pxr import Usd, UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert len(validators) > 10
    context = UsdValidation.ValidationContext(validators)
    for usda in sorted((rendered / "usd").glob("*.usda")):
        errors = context.Validate(Usd.Stage.Open(str(usda)))
        assert not errors, [(e.GetName(), e.GetMessage()) for e in errors][:5]


def test_usd_stage_reprojects_an_object(rendered):
    from pxr import Gf, Usd, UsdGeom

    stage = Usd.Stage.Open(str(rendered / "usd" / "000000.usda"))
    gt = load(rendered, "train_pbr/000000/scene_gt.json")
    cam_prim = UsdGeom.Camera(stage.GetPrimAtPath("/World/Cameras/view_000"))
    frustum = cam_prim.GetCamera(Usd.TimeCode.Default()).frustum
    view, projm = frustum.ComputeViewMatrix(), frustum.ComputeProjectionMatrix()
    objects = stage.GetPrimAtPath("/World/Objects").GetChildren()
    assert len(objects) == len(gt["0"])
    w, h = 320, 240
    K = np.reshape(load(rendered, "train_pbr/000000/scene_camera.json")["0"]["cam_K"], (3, 3))
    obj = objects[0]
    g = gt["0"][int(obj.GetAttribute("datagen:instance_id").Get())]
    R, t = np.reshape(g["cam_R_m2c"], (3, 3)), np.asarray(g["cam_t_m2c"]) / 1000.0
    labels = []
    for part in obj.GetChildren():
        mesh = UsdGeom.Mesh(part)
        M = UsdGeom.Xformable(part).ComputeLocalToWorldTransform(Usd.TimeCode.Default())
        pts = np.asarray(mesh.GetPointsAttr().Get())[::50]
        for p in pts:
            world = M.Transform(Gf.Vec3d(*map(float, p)))
            clip = Gf.Vec4d(world[0], world[1], world[2], 1.0) * view * projm
            ndc = np.array([clip[0], clip[1]]) / clip[3]
            uv_usd = np.array([(ndc[0] + 1) / 2 * w - 0.5, (1 - ndc[1]) / 2 * h - 0.5])
            pc = R @ p + t  # the same point through our pose and K
            uv = (K @ pc)[:2] / pc[2]
            assert np.abs(uv_usd - uv).max() < 0.05
        labels.append(part.GetAttribute("semantics:labels:affordance").Get()[0])
    assert set(labels) <= {"grasp", "pound", "scoop", "support", "screw"} and labels


@pytest.mark.parametrize("args, message", [
    (["--objects", "anvil"], "unknown object 'anvil'"),
    (["--resolution", "0x480"], "width and height must be positive"),
    (["--backgrounds", "/nonexistent/photos", "--preset", "dr"], "background folder not found"),
    (["--intrinsics", "1,2,3"], "expected fx,fy,cx,cy"),
])
def test_bad_arguments_are_one_line_and_exit_2(tmp_path, args, message):
    out = tmp_path / "out"
    res = runner.invoke(app, ["render", "--out", str(out), *args])
    assert res.exit_code == 2, res.output
    assert message in res.output.replace("\n", "")
    assert [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert not out.exists()


@pytest.mark.parametrize("yaml_text, message", [
    ("objects_per_scene: [4, 2]\n", "objects_per_scene: min 4 > max 2"),
    ("objects_per_scene: [0, 0]\n", "at least 1 object"),
    ("camera: {distance: [1.0, 0.5]}\n", "camera.distance: min 1.0 > max 0.5"),
    ("camera: {pitch_deg: [10, 95]}\n", "pitch_deg must lie inside (0, 90)"),
    ("scenes: 0\n", "scenes"),
    ("colour: red\n", "colour"),
    ("clutter_per_scene: [5, 2]\n", "clutter_per_scene: need 0 <= min <= max <= 32"),
    ("object_share: [0.2, 1.5]\n", "object_share: need 0 < min <= max < 1"),
    ("furniture: maybe\n", "furniture"),
    ("clutter_kinds: [sofa]\n", "clutter_kinds: unknown 'sofa'"),
])
def test_bad_config_is_one_line_and_exit_2(tmp_path, yaml_text, message):
    cfg = tmp_path / "scene.yaml"
    cfg.write_text(yaml_text)
    out = tmp_path / "out"
    res = runner.invoke(app, ["render", "--config", str(cfg), "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert message in res.output.replace("\n", ""), res.output
    assert not out.exists()


def test_dr_photo_backgrounds(tmp_path):
    """Photos are drawn as backgrounds, covered to the image border and behind the objects."""
    photos = tmp_path / "photos"
    photos.mkdir()
    img = np.zeros((90, 120, 3), np.uint8)
    img[:, :, 1] = 200  # a green "photo" (BGR)
    cv2.imwrite(str(photos / "green.png"), img)
    out = tmp_path / "out"
    # from 1-1.4 m the table does not fill the view (the photo shows where no ray hits)
    run_render(RenderConfig(**{**SMALL, "scenes": 1, "views": 4}, preset="dr",
                            backgrounds=str(photos), image_format="png", object_share=None,
                            camera={"distance": (1.0, 1.4)}),
               out, seed=1)
    views = json.loads((out / ".done/000000.json").read_text())["views"]
    photo = [v for v in views if v["background"] == "photo"]
    assert photo, [v["background"] for v in views]  # seed 1 draws a photo (kinds are random)
    for v in photo:
        rgb = cv2.imread(str(out / v["files"]["rgb"]))
        depth = cv2.imread(str(out / v["files"]["depth"]), -1)
        # background pixels off the silhouettes (edge pixels blend: anti-aliasing)
        bg = cv2.erode((depth == 0).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        assert bg.sum() > 500
        assert (np.abs(rgb[bg].astype(int) - [0, 200, 0]) <= 1).all()
        assert not (np.abs(rgb[~bg].astype(int) - [0, 200, 0]) <= 1).all(axis=1).all()
    assert validate(out).summary() == []


def _views(out: Path) -> list[dict]:
    return [v for p in sorted((out / ".done").glob("0*.json"))
            for v in json.loads(p.read_text())["views"]]


def test_an_optional_stage_changes_no_other_draw(tmp_path):
    """Depth noise and more DR lights draw from their own streams: the cameras, the objects
    and their poses stay; only the depth images (noise) and RGB (lights) change."""
    base = dict(SMALL, preset="dr")
    runs = {"plain": RenderConfig(**base),
            "noise": RenderConfig(**base, depth_noise="kinect"),
            "lights": RenderConfig(**base, dr_lights=3)}
    for name, cfg in runs.items():
        run_render(cfg, tmp_path / name, seed=3)
    plain = _views(tmp_path / "plain")
    for name in ("noise", "lights"):
        other = _views(tmp_path / name)
        assert [v["T_cam_world"] for v in other] == [v["T_cam_world"] for v in plain]
        assert [[i["T_cam_obj"] for i in v["instances"]] for v in other] == \
            [[i["T_cam_obj"] for i in v["instances"]] for v in plain]
        assert [v["background"] for v in other] == [v["background"] for v in plain]
    a, n = tree_digest(tmp_path / "plain"), tree_digest(tmp_path / "noise")
    changed = {k for k in a if a[k] != n[k]}
    # scene_gt_info: px_count_valid counts the pixels with a depth measurement (BOP)
    assert changed and all("/depth/" in k or k.startswith(("coco/", "dataset")) or
                           k.endswith("scene_gt_info.json") for k in changed)
    assert [v["lights"] for v in _views(tmp_path / "lights")] == [3] * len(plain)
    assert validate(tmp_path / "noise").summary() == []
    assert validate(tmp_path / "lights").summary() == []
    # kinect noise: missing returns inside the objects, none in the exact depth
    v = _views(tmp_path / "noise")[0]
    dn = cv2.imread(str(tmp_path / "noise" / v["files"]["depth"]), -1)
    dp = cv2.imread(str(tmp_path / "plain" / v["files"]["depth"]), -1)
    on = cv2.imread(str(tmp_path / "plain" / v["files"]["part_label"]), -1) > 0
    assert (dp[on] > 0).all() and (dn[on] == 0).any()


def test_pair_preset_gives_pr_and_dr_twins_with_identical_labels(tmp_path):
    cfg = RenderConfig(**{**SMALL, "scenes": 1, "views": 2}, preset="pair")
    out = tmp_path / "pair"
    man = run_render(cfg, out, seed=4)
    views = _views(out)
    assert [(v["im_id"], v["style"], v["pair_im_id"]) for v in views] == \
        [(0, "pr", 2), (1, "pr", 3), (2, "dr", 0), (3, "dr", 1)]
    sd = out / "train_pbr/000000"
    digest = tree_digest(sd)
    for v in views[:2]:
        a, b = v["im_id"], v["pair_im_id"]
        assert v["T_cam_world"] == views[b]["T_cam_world"]
        for sub in ("part_label", "affordance_label"):
            assert digest[f"{sub}/{a:06d}.png"] == digest[f"{sub}/{b:06d}.png"]
        n = len(v["instances"])
        for sub in ("mask", "mask_visib"):
            for k in range(n):
                assert digest[f"{sub}/{a:06d}_{k:06d}.png"] == digest[f"{sub}/{b:06d}_{k:06d}.png"]
        assert digest[f"rgb/{a:06d}.jpg"] != digest[f"rgb/{b:06d}.jpg"]
        assert views[b]["instances"] == v["instances"]
    gt = json.loads((sd / "scene_gt.json").read_text())
    assert gt["0"] == gt["2"] and gt["1"] == gt["3"]
    assert man["scenes"]["pairs"] == [[0, 0, 2], [0, 1, 3]]
    images = json.loads((out / "coco/objects.json").read_text())["images"]
    assert [im["pair_im_id"] for im in images] == [2, 3, 0, 1]
    assert man["scenes"]["styles"] == {"pr": 0, "dr": 0, "pair": 1}
    assert validate(out).summary() == []


@pytest.mark.parametrize("formats", [["coco"], ["bop"], ["coco", "usd"]])
def test_formats_write_only_what_they_name(tmp_path, formats):
    out = tmp_path / "out"
    man = run_render(RenderConfig(**{**SMALL, "scenes": 1}, formats=formats,
                                  ), out, seed=0)
    files = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    has = {"coco": any(f.startswith("coco/") for f in files),
           "bop": any(f.endswith("scene_gt.json") or "/mask" in f for f in files),
           "usd": any(f.startswith("usd/") for f in files)}
    assert {k for k, v in has.items() if v} == set(formats)
    assert man["formats"] == formats
    # the frame images every format shares are always there
    assert any("/rgb/" in f for f in files) and any("/part_label/" in f for f in files)
    assert validate(out).summary() == []


def test_unknown_format_is_refused_before_anything_is_written(tmp_path):
    out = tmp_path / "out"
    res = runner.invoke(app, ["render", "--out", str(out), "--formats", "coco,vrml"])
    assert res.exit_code == 2 and "formats" in res.output and not out.exists()


def test_bin_support_keeps_objects_inside_its_walls(tmp_path):
    cfg = tmp_path / "bin.yaml"
    cfg.write_text("support: bin\nsupport_size: [0.4, 0.3]\nscenes: 2\nviews: 1\n"
                   "width: 160\nheight: 120\n")
    out = tmp_path / "out"
    res = runner.invoke(app, ["render", "--config", str(cfg), "--out", str(out)])
    assert res.exit_code == 0, res.output
    for p in sorted((out / ".done").glob("0*.json")):
        for T in json.loads(p.read_text())["T_world_objs"]:
            x, y, z = np.asarray(T)[:3, 3]
            assert abs(x) < 0.2 and abs(y) < 0.15 and -0.01 < z < 0.3  # may lie stacked
    assert json.loads((out / "dataset.json").read_text())["config"]["support"] == "bin"
    assert validate(out).summary() == []


def test_camera_preset_is_scaled_to_the_resolution(tmp_path):
    out = tmp_path / "out"
    res = runner.invoke(app, ["render", "--out", str(out), "--camera-model", "zed", "--resolution",
                              "320x180", "--scenes", "1", "--views", "1"])
    assert res.exit_code == 0, res.output
    K = json.loads((out / "train_pbr/000000/scene_camera.json").read_text())["0"]["cam_K"]
    # ZED HD720: fx 700, cx 639.5 at 1280x720; a quarter: 175, (639.5 + 0.5) / 4 - 0.5
    assert K == pytest.approx([175.0, 0, 159.5, 0, 175.0, 89.5, 0, 0, 1])


def test_physics_retries_a_failed_drop_and_reports_a_hopeless_one(repo):
    """Objects dropped onto a support too small for them fall off: the drop is retried with
    new poses, and after max_attempts the scene fails with a clear message."""
    from datagen.scene.physics import Physics, Support

    tools = [load_object(repo / "part_specs" / f"{n}.yaml")
             for n in ("mallet", "spatula", "wooden_spoon", "screwdriver")]
    mallet, spatula = tools[:2]
    ok = Physics(Support("table", (0.15, 0.1)), max_attempts=8)
    drop = ok.drop(tools, np.random.default_rng(7))  # its first four attempts fall off
    assert drop.attempts == 5 and drop.rest_motion_m < 1e-3
    assert all(abs(T[0, 3]) < 0.125 and abs(T[1, 3]) < 0.1 for T in drop.poses)
    ok.close()
    hopeless = Physics(Support("table", (0.02, 0.02)), max_attempts=2)
    with pytest.raises(RuntimeError, match="no stable drop of 2 objects in 2 attempts"):
        hopeless.drop([mallet, spatula], np.random.default_rng(0))
    hopeless.close()


def test_a_failed_drop_is_one_line_and_exit_2(tmp_path):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text("support_size: [0.02, 0.02]\nscenes: 1\nviews: 1\nwidth: 80\n"
                   "height: 60\nmax_steps: 60\n")
    res = runner.invoke(app, ["render", "--config", str(cfg), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2, res.output
    assert "scene 0: no stable drop" in res.output.replace("\n", "")


@pytest.mark.parametrize("model", ["xtion", "kinect", "stereo"])
def test_depth_noise_models(model):
    rng = np.random.default_rng(0)
    K = np.array([[300.0, 0, 79.5], [0, 300.0, 59.5], [0, 0, 1]])
    z = np.full((120, 160), 1.2, np.float32)
    z[40:80, 60:100] = 0.8  # a box in front of a wall
    noisy = depth_noise.apply(z, K, model, rng)
    valid = noisy > 0
    assert 0.8 < valid.mean() < 1.0  # some pixels lost (edges, occlusion band, dropouts)
    err = np.abs(noisy[valid] - z[valid])
    assert np.median(err) < 0.01 and err.max() < 0.05
    if model == "stereo":  # the band left of the box is missing
        # the camera's fx * 50 mm * step(1/z) = 6.25 px: columns 54-59
        assert not valid[40:80, 55:59].any() and valid[40:80, 20:40].mean() > 0.98
    else:
        # shadows on both sides (projector and IR camera): fx * b * step(1/z) = 3.75 px
        assert valid[40:80, 57:60].mean() < 0.1 and valid[40:80, 100:103].mean() < 0.1
        assert valid[40:80, 20:40].mean() > 0.95
        # whole millimetres, noise correlated in space
        assert np.allclose(noisy[valid] * 1000, np.round(noisy[valid] * 1000), atol=1e-3)
        res = np.where(valid, noisy - z, np.nan)[:, 5:50]
        a, b = res[:, :-1].ravel(), res[:, 1:].ravel()
        ok = np.isfinite(a) & np.isfinite(b)
        assert np.corrcoef(a[ok], b[ok])[0, 1] > 0.5  # white: 0 (0.93 at 640 px: scaled)
        # frames of one scene share part of their noise (real: 0.69)
        f1 = depth_noise.apply(z, K, model, np.random.default_rng(1),
                               pattern=np.random.default_rng(9))
        f2 = depth_noise.apply(z, K, model, np.random.default_rng(2),
                               pattern=np.random.default_rng(9))
        m = (f1 > 0) & (f2 > 0) & (np.abs(z - 1.2) < 1e-6)
        assert 0.4 < np.corrcoef(f1[m] - z[m], f2[m] - z[m])[0, 1] < 0.9
    assert depth_noise.apply(z, K, "none", rng) is z


def test_non_convex_meshes_go_through_vhacd_and_come_to_rest(repo):
    from datagen.scene.physics import Physics, Support, collision_file, convex_pieces
    from datagen.specs.load import simple_model

    torus = simple_model("distractor_torus", 905, repo / "meshes/distractors/torus.obj")
    mallet = load_object(repo / "part_specs" / "mallet.yaml")
    assert convex_pieces(torus.mesh) is None  # a ring is not convex: V-HACD
    assert convex_pieces(mallet.mesh) is not None  # handle and head are
    text = collision_file(torus).read_text()
    assert text.count("\no ") + text.startswith("o ") >= 4  # several convex pieces
    drop = Physics(Support()).drop([torus, mallet], np.random.default_rng(1))
    assert drop.rest_motion_m < 1e-3
    assert all(-0.01 < T[2, 3] < 0.1 for T in drop.poses)  # lying on the table


def test_a_scene_does_not_depend_on_what_the_worker_rendered_before(tmp_path):
    """A worker keeps per-model shading meshes and the collision shapes between scenes; a
    scene's files must be byte-identical whether it is a worker's first or follows others."""
    from datagen.jobs.render import work
    from datagen.scene.world import setup

    cfg = RenderConfig(**{**SMALL, "views": 1}, preset="mix")
    config = {"render": cfg.model_dump(mode="json"), "mask_format": "rle"}

    def scene_files(ctx, index: int, out: Path) -> dict:  # noqa: ANN001
        ctx.out = out
        work(ctx, index, Streams(0, index))
        return tree_digest(out)

    fresh = {}
    for index in (3, 4):  # a DR scene, a PR scene, each in a new worker
        ctx = setup(config, tmp_path / "unused")
        fresh[index] = scene_files(ctx, index, tmp_path / f"fresh{index}")
        ctx.close()
    ctx = setup(config, tmp_path / "unused")
    scene_files(ctx, 2, tmp_path / "warm2")
    assert scene_files(ctx, 3, tmp_path / "warm3") == fresh[3]
    assert scene_files(ctx, 4, tmp_path / "warm4") == fresh[4]
    assert scene_files(ctx, 3, tmp_path / "again3") == fresh[3]
    ctx.close()


def test_exact_depth_has_no_z_buffer_steps(tmp_path):
    """--depth-noise none: the table top's depth is the plane's own to the PNG's 0.1 mm
    (pybullet's depth buffer was a staircase of z^2/656 m: 0.8 mm steps at 0.75 m)."""
    out = tmp_path / "out"
    # no clutter: a magazine 6 mm thick would pass for the table top below
    run_render(RenderConfig(**{**SMALL, "scenes": 1}, preset="pr", clutter_per_scene=(0, 0)),
               out, seed=2)
    cams = load(out, "train_pbr/000000/scene_camera.json")
    for im, c in cams.items():
        K = np.asarray(c["cam_K"]).reshape(3, 3)
        R = np.asarray(c["cam_R_w2c"]).reshape(3, 3)
        t = np.asarray(c["cam_t_w2c"]) / 1000.0
        depth = cv2.imread(str(out / f"train_pbr/000000/depth/{int(im):06d}.png"), -1) * 1e-4
        rays = pixel_rays(K, depth.shape[1], depth.shape[0])  # (x, y, 1) per pixel
        # the table top z_world = 0: p_cam = z ray with (R e_z) . (p_cam - t) = 0
        n = R[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            z = float(n @ t) / (rays @ n)
        objects = cv2.imread(str(out / f"train_pbr/000000/part_label/{int(im):06d}.png"), -1)
        objects = cv2.dilate((objects > 0).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        table = (np.abs(depth - z) < 0.01) & (depth > 0) & ~objects
        # off the table's edge (its side face meets the plane there)
        table = cv2.erode(table.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        assert table.sum() > 5000
        err = np.abs(depth - z)[table]
        assert np.percentile(err, 99.9) < 6e-5, np.percentile(err, [50, 99, 99.9])
        # rows of a slanted plane differ as the geometry says, not in steps
        assert (np.diff(depth, axis=0)[table[1:] & table[:-1]] == 0).mean() < 0.05
