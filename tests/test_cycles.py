"""`datagen render --renderer cycles`: the colour image path-traced by Blender's Cycles, the
labels the ray caster's. Renders are tiny (at most 64 x 48, a few samples); tests that
need bpy skip without it: they run in .venv-cycles (`bash .ci/setup.sh cycles`, which
.ci/run calls), on the numpy < 2 stack that bpy pins."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
from helpers import assert_same_labels, tree_digest
from typer.testing import CliRunner

from datagen.cli import app
from datagen.geometry.camera import Camera
from datagen.geometry.se3 import inv_T, look_at, make_T
from datagen.jobs.render import run_render
from datagen.render import cycles
from datagen.render.materials import Material, surface
from datagen.render.recorded import RecordedScene, edge_band, index_agreement
from datagen.render.shading import AreaLight, Lighting, box_mesh
from datagen.scene.config import RenderConfig
from datagen.specs.load import load_object

runner = CliRunner()
TINY = dict(scenes=1, views=1, width=64, height=48, objects_per_scene=(3, 3),
            clutter_per_scene=(1, 2), preset="pair", formats=["coco", "bop"])
#: off-centre principal point and fx != fy: the camera translation is exact or this fails
CAM = Camera.from_fxfy(58.0, 61.5, 30.7, 22.2, 64, 48)


_RENDERER: list = []


@pytest.fixture
def blender():
    """One Blender session for these tests, made again when another renderer (a run, the
    HDRI test) has reset Blender since."""
    pytest.importorskip("bpy")
    if not _RENDERER or not _RENDERER[0].live:
        if _RENDERER:
            _RENDERER.pop().close()
        _RENDERER.append(cycles.CyclesRenderer(cycles.CyclesSettings(samples=4,
                                                                     denoiser="none",
                                                                     bounces=2)))
    return _RENDERER[0]


def test_a_retired_renderer_refuses_to_render(blender):
    other = cycles.CyclesRenderer(cycles.CyclesSettings(samples=1))
    try:
        assert other.live and not blender.live
        with pytest.raises(RuntimeError, match="retired"):
            blender.render(_plane_scene(), CAM, _view(), Lighting(()), seed=1)
    finally:
        other.close()


def _plane_scene(tag_cube: int = 1) -> RecordedScene:
    sc = RecordedScene(1)
    v, f = box_mesh((1.0, 1.0, 0.01))
    sc.add(v, f, make_T(np.eye(3), np.array([0, 0, -0.01])), Material((0.8, 0.8, 0.8), 1.0, 0.0))
    v, f = box_mesh((0.04, 0.05, 0.03))
    sc.add(v, f, make_T(np.eye(3), np.array([0.08, -0.03, 0.03])),
           Material((0.8, 0.2, 0.2), 0.5, 0.04), tag=tag_cube, part=1)
    return sc


def _view(distance: float = 0.9) -> np.ndarray:
    return inv_T(look_at(np.array([0.05, 0.15, 0.9]) * distance / 0.9, np.zeros(3)))


def test_camera_reproduces_K_in_blenders_own_frame(blender):
    """Blender's view frame (the image rectangle at depth 1 in its camera frame) and the
    world scale along y give back fx, fy, cx, cy of K (OpenCV pixel centres)."""
    blender.set_camera(CAM, _view())
    corners = np.array([tuple(c) for c in blender._cam.data.view_frame(
        scene=blender.bpy.context.scene)])
    z = -corners[:, 2].mean()
    x0, x1 = corners[:, 0].min() / z, corners[:, 0].max() / z
    y0, y1 = corners[:, 1].min() / z, corners[:, 1].max() / z  # y up (OpenGL)
    W, H = CAM.width, CAM.height
    fx = W / (x1 - x0)
    cx = -0.5 - x0 * fx  # the left image edge is u = -0.5
    s = cycles.camera_params(CAM)["y_scale"]  # the scene is scaled by fy / fx along y
    fy_frame = H / (y1 - y0)
    cy = -0.5 + y1 * fy_frame  # the top edge (largest y) is v = -0.5
    assert fx == pytest.approx(CAM.K[0, 0], rel=1e-6)
    assert fy_frame * s == pytest.approx(CAM.K[1, 1], rel=1e-6)
    assert cx == pytest.approx(CAM.K[0, 2], abs=1e-4)
    assert cy == pytest.approx(CAM.K[1, 2], abs=1e-4)


def test_object_index_pass_agrees_with_the_ray_cast_mask_off_edges(blender):
    """Cycles' object-index pass against the ray caster's tags at pixel centres: equal
    everywhere but within 1 px of an edge, for a shipped tool and a box seen by an
    off-centre, non-square-pixel camera."""
    sc = _plane_scene(tag_cube=2)
    from datagen.paths import specs_dir
    from datagen.scene.looks import add_object, pr_materials

    tool = load_object(specs_dir() / "mallet.yaml")
    T = make_T(np.eye(3), np.array([-0.06, 0.02, 0.02]))
    add_object(sc, tool, T, pr_materials(tool), 1)
    light = Lighting((AreaLight((0.2, 0.1, 1.2), 0.1, (1, 1, 1), 1.0),))
    shaded = sc.render(CAM, _view(0.4), light, np.random.default_rng(0), 1)
    img = blender.render(sc, CAM, _view(0.4), light, seed=1)
    assert set(np.unique(shaded.tag)) == {0, 1, 2}
    off = ~edge_band(shaded.tag.astype(np.int64))
    assert off.sum() > 0.8 * shaded.tag.size
    assert np.array_equal(img.object_index[off], shaded.tag[off].astype(np.int32))
    assert index_agreement(img.object_index, shaded.tag) == 1.0
    # and the check can fail: a principal point 2 px off breaks it along the objects' sides
    K = CAM.K.copy()
    K[0, 2] += 2
    img2 = blender.render(sc, Camera(K, CAM.width, CAM.height), _view(0.4), light, seed=1)
    assert (img2.object_index[off] != shaded.tag[off]).sum() > 10


def test_light_power_and_flat_faces_match_the_ray_casters_direct_light(blender):
    """A white diffuse floor under one small light, no ambient, no bounces: Cycles' linear
    pixels equal the ray caster's irradiance x albedo (the watts conversion, flat box
    faces) within a few percent across the image."""
    sc = _plane_scene()
    light = Lighting((AreaLight((0.0, 0.0, 1.5), 0.01, (1, 1, 1), 0.5, 1.5),),
                     ambient=(0.0, 0.0, 0.0))
    shaded = sc.render(CAM, _view(), light, np.random.default_rng(0), 1)
    img = blender.render(sc, CAM, _view(), light, seed=3)
    ray = (shaded.rgb / 255.0) ** 2.2
    # the floor away from the box and out of its shadow
    floor = (shaded.tag == 0) & ~edge_band(shaded.tag.astype(np.int64), 2) & \
        (ray[..., 0] > 0.5 * ray[..., 0].max())
    assert floor.sum() > 0.5 * floor.size
    ratio = img.linear[floor, 0] / ray[floor, 0]
    assert np.median(ratio) == pytest.approx(1.0, abs=0.03)
    assert np.percentile(ratio, 5) > 0.9 and np.percentile(ratio, 95) < 1.1


def test_textures_keep_their_mapping(blender):
    """A box-mapped tile texture: Cycles shows the grout lines and tile tones where the ray
    caster does (the high-passed images correlate; mirrored ones do not), so the
    per-corner UVs follow the material's metric mapping."""
    sc = RecordedScene(1)
    v, f = box_mesh((0.3, 0.3, 0.01))
    mat = surface("tiles", np.random.default_rng(2), (0.6, 0.6), 600.0)
    sc.add(v, f, make_T(np.eye(3), np.array([0, 0, -0.01])), mat)
    light = Lighting((AreaLight((0, 0, 2.0), 0.05, (1, 1, 1), 1.0),), ambient=(0.3, 0.3, 0.3))
    T = inv_T(look_at(np.array([0.0, 0.1, 0.5]), np.zeros(3)))
    a = cv2.cvtColor(sc.render(CAM, T, light, np.random.default_rng(0), 1).rgb,
                     cv2.COLOR_RGB2GRAY).astype(np.float32)
    b = cv2.cvtColor(blender.render(sc, CAM, T, light, seed=1).rgb,
                     cv2.COLOR_RGB2GRAY).astype(np.float32)
    ga, gb = (x - cv2.GaussianBlur(x, (0, 0), 2) for x in (a, b))  # lines and tile tones
    assert np.corrcoef(ga.ravel(), gb.ravel())[0, 1] > 0.5
    for wrong in (gb[::-1], gb[:, ::-1]):  # what a flipped v or u would give
        assert abs(np.corrcoef(ga.ravel(), wrong.ravel())[0, 1]) < 0.2


def test_same_seed_same_pixels_other_seed_other_noise(blender):
    sc = _plane_scene()
    light = Lighting((AreaLight((0.3, 0.2, 1.0), 0.3, (1, 1, 1), 1.0),))
    a = blender.render(sc, CAM, _view(), light, seed=11)
    b = blender.render(sc, CAM, _view(), light, seed=11)
    c = blender.render(sc, CAM, _view(), light, seed=12)
    assert np.array_equal(a.linear, b.linear)
    assert not np.array_equal(a.linear, c.linear)


def test_hdri_lights_the_scene(blender, tmp_path):
    """--hdri: an environment image replaces the ambient colour (a red sky tints the
    floor red where no light reaches)."""
    hdr = tmp_path / "red.hdr"
    sky = np.zeros((16, 32, 3), np.float32)
    sky[..., 2] = 1.0  # BGR: red
    assert cv2.imwrite(str(hdr), sky)
    cycles.check_hdri(hdr)
    r = cycles.CyclesRenderer(cycles.CyclesSettings(samples=4, denoiser="none", bounces=1,
                                                    hdri=str(hdr)))
    try:
        img = r.render(_plane_scene(), CAM, _view(), Lighting(()), seed=1)
    finally:
        r.close()
    mean = img.linear.reshape(-1, 3).mean(0)
    assert mean[0] > 0.2 and mean[1] < 0.05 * mean[0] and mean[2] < 0.05 * mean[0]


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    pytest.importorskip("bpy")
    root = tmp_path_factory.mktemp("cycles")
    ray = run_render(RenderConfig(**TINY), root / "raycast", seed=4, command="datagen render")
    cyc = run_render(RenderConfig(**TINY, renderer="cycles",
                                  cycles={"samples": 4, "bounces": 2}),  # type: ignore[arg-type]
                     root / "cycles", seed=4, command="datagen render")
    return root, ray, cyc


def test_labels_are_byte_identical_to_the_raycast_run(both):
    """Every file but the colour images, dataset.json and the done records is the same
    byte for byte: COCO views, BOP scene files, masks, depth, part and affordance labels
    (a pair scene: a PR and a DR view, the DR one on a background)."""
    root, _, _ = both
    assert_same_labels(root / "raycast", root / "cycles")  # the colour images Cycles'


def test_manifest_records_the_renderer_and_the_index_check(both):
    root, ray, cyc = both
    assert ray["renderer"]["name"] == "raycast"
    r = cyc["renderer"]
    assert r["name"] == "cycles" and r["samples"] == 4 and r["bounces"] == 2
    assert r["denoiser"] == "openimagedenoise" and r["bpy_version"] == cycles.bpy_version()
    assert cyc["config"]["renderer"] == "cycles"
    check = cyc["scenes"]["cycles_index_agreement"]
    assert check["n"] == 2 and check["min"] == 1.0
    on_disk = json.loads((root / "cycles" / "dataset.json").read_text())
    assert on_disk["renderer"] == json.loads(json.dumps(r))
    img = cv2.imread(str(root / "cycles" / "train_pbr" / "000000" / "rgb" / "000000.jpg"))
    assert img is not None and img.shape == (48, 64, 3) and img.std() > 5


def test_a_killed_run_resumes_to_the_same_files_colour_included(tmp_path):
    """Kill + --resume: a scene redone in a fresh Blender session writes the same bytes,
    colour images included (Cycles on the CPU is deterministic for a seed: tested here
    across sessions; docs/usage.md)."""
    pytest.importorskip("bpy")
    # nothing that needs V-HACD (a torus, some clutter): its cache is fresh per test session
    cfg = RenderConfig(**{**TINY, "scenes": 2, "preset": "mix", "width": 32, "height": 24,
                          "clutter_per_scene": (0, 0)}, distractors_per_scene=(0, 0),
                       flying_distractors=(0, 0), renderer="cycles",
                       cycles={"samples": 2})  # type: ignore[arg-type]
    run_render(cfg, tmp_path / "ref", seed=9)
    out = tmp_path / "ds"
    shutil.copytree(tmp_path / "ref", out)
    (out / "dataset.json").unlink()  # as if killed before the merge, scene 1 unfinished
    (out / ".done" / "000001.json").unlink()
    for p in (out / "train_pbr" / "000001").rglob("*"):
        if p.is_file():
            p.unlink()
    run_render(cfg, out, seed=9, resume=True)
    assert tree_digest(out) == tree_digest(tmp_path / "ref")


@pytest.mark.parametrize("command", ["render", "demo"])
def test_without_bpy_cycles_is_one_line_and_exit_2(tmp_path, monkeypatch, command):
    monkeypatch.setattr(cycles, "bpy_version", lambda: None)
    out = tmp_path / "out"
    res = runner.invoke(app, [command, "--out", str(out), "--renderer", "cycles"])
    assert res.exit_code == 2, res.output
    line = res.output.strip()
    assert "\n" not in line and "datagen[cycles]" in line
    assert not out.exists()


@pytest.mark.parametrize("make, message", [
    (lambda p: p / "missing.hdr", "not found"),
    (lambda p: (p / "broken.hdr").write_bytes(b"#?RADIANCE\nnot really") and p / "broken.hdr",
     "does not decode"),
    (lambda p: (p / "broken.exr").write_bytes(b"\x76\x2f\x31\x01xx") and p / "broken.exr",
     "cannot be read"),
    (lambda p: (p / "sky.gif").write_bytes(b"GIF89a") and p / "sky.gif", "unknown type"),
])
def test_bad_hdri_is_one_line_and_exit_2(tmp_path, monkeypatch, make, message):
    pytest.importorskip("OpenEXR", reason="the cycles extra (.venv-cycles) runs this")
    monkeypatch.setattr(cycles, "bpy_version", lambda: "5.0.1")  # as if installed
    out = tmp_path / "out"
    res = runner.invoke(app, ["render", "--out", str(out), "--renderer", "cycles",
                              "--hdri", str(make(tmp_path))])
    assert res.exit_code == 2, res.output
    assert "\n" not in res.output.strip() and message in res.output
    assert not out.exists()


def test_hdri_without_cycles_is_refused(tmp_path):
    hdr = tmp_path / "sky.hdr"
    cv2.imwrite(str(hdr), np.ones((4, 8, 3), np.float32))
    res = runner.invoke(app, ["render", "--out", str(tmp_path / "o"), "--hdri", str(hdr)])
    assert res.exit_code == 2 and "--renderer cycles" in res.output


def test_exr_reader_reads_what_blender_writes(blender):
    """The EXR reader against Blender's own float image saving (independent of rendering):
    a known gradient written by bpy comes back exactly, rows top down."""
    bpy = blender.bpy
    h, w = 6, 10
    img = bpy.data.images.new("gradient", w, h, alpha=True, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"  # saved as is (before the pixels)
    px = np.zeros((h, w, 4), np.float32)
    px[..., 0] = np.arange(w)[None, :] / 7.0
    px[..., 1] = np.arange(h)[:, None] / 3.0  # Blender row 0 = bottom
    px[..., 3] = 1.0
    img.pixels.foreach_set(px.ravel())
    path = blender._tmp / "gradient.exr"
    img.filepath_raw = str(path)
    img.file_format = "OPEN_EXR"
    img.save()
    bpy.data.images.remove(img)
    ch = cycles.read_exr(path)
    r = next(v for k, v in ch.items() if k.endswith("R"))
    g = next(v for k, v in ch.items() if k.endswith("G"))
    assert r.shape == (h, w)
    assert np.allclose(r, px[::-1, :, 0], atol=1e-3)
    assert np.allclose(g, px[::-1, :, 1], atol=1e-3)


def test_demo_with_cycles_keeps_pybullets_labels(tmp_path):
    """demo --renderer cycles: pybullet ("auto") still draws the labels and depth; only
    rgb/ differs from a plain demo run."""
    pytest.importorskip("bpy")
    from datagen.jobs.demo import DemoConfig, run_demo

    base = dict(images=2, width=64, height=48, formats=["coco", "bop"])
    plain = run_demo(DemoConfig(**base), tmp_path / "auto", seed=2)  # type: ignore[arg-type]
    traced = run_demo(DemoConfig(**base, renderer="cycles", samples=2),  # type: ignore[arg-type]
                      tmp_path / "cycles", seed=2)
    a, b = tree_digest(tmp_path / "auto"), tree_digest(tmp_path / "cycles")
    assert a.keys() == b.keys()
    differ = sorted(k for k in a if a[k] != b[k])
    assert differ == sorted([k for k in a if "/rgb/" in k] + ["dataset.json"])
    assert plain["renderer"]["name"] == "auto" and traced["renderer"]["name"] == "cycles"


def test_a_mesh_texture_survives_the_next_scenes_build(blender):
    """A model's own texture (UV-mapped, the same image array in every scene, as
    `part_meshes` caches it) is still drawn after the next scene is built; and the UVs
    keep OBJ's convention (v up): the texture's top half shows at the quad's top."""
    from datagen.render.materials import textured

    tex = np.zeros((8, 8, 3), np.uint8)
    tex[:4] = (255, 40, 40)  # top rows (v > 0.5): red
    tex[4:] = (40, 40, 255)  # bottom: blue
    v = np.array([[-0.2, -0.2, 0], [0.2, -0.2, 0], [0.2, 0.2, 0], [-0.2, 0.2, 0]])
    f = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)  # world +y = v up
    T = inv_T(look_at(np.array([0.0, -0.001, 0.6]), np.zeros(3)))
    light = Lighting((AreaLight((0, 0, 1.0), 0.05, (1, 1, 1), 1.0),), ambient=(0.2, 0.2, 0.2))
    means = []
    for _ in range(2):  # two scenes, each with its own Material of the same image
        sc = RecordedScene(1)
        sc.add(v, f, np.eye(4), textured(tex, 0.9, 0.0, "uv"), uv=uv, tag=1, part=1)
        img = blender.render(sc, CAM, T, light, seed=1)
        ray = sc.render(CAM, T, light, np.random.default_rng(0), 1)
        world_y_up = ray.rgb[10, 32].astype(int)  # which half the ray caster shows on top
        means.append((img.rgb[10, 32].astype(int), world_y_up))
    for traced, ray_top in means:
        assert (traced[0] > traced[2]) == (ray_top[0] > ray_top[2])
        assert abs(int(traced[0]) - int(traced[2])) > 60
