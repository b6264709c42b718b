"""`datagen render --renderer pybullet`: the colour image drawn by pybullet (TinyRenderer,
EGL; on this CPU EGL is Mesa's llvmpipe) from the recorded scene, the labels the ray
caster's. Renders are small (at most 160 x 120)."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
from helpers import assert_same_labels, kill_and_resume, tree_digest, two_part_spec
from typer.testing import CliRunner

from datagen.cli import app
from datagen.geometry.camera import Camera
from datagen.geometry.se3 import inv_T, look_at, make_T
from datagen.jobs.render import run_render
from datagen.render import pybullet_drawer
from datagen.render.materials import Material, solid, surface, textured
from datagen.render.pybullet_drawer import PybulletDrawer, PybulletSettings
from datagen.render.pybullet_scene import fit_light, obj_text
from datagen.render.recorded import RecordedScene, edge_band, index_agreement
from datagen.render.shading import AreaLight, Lighting, box_mesh
from datagen.scene.config import RenderConfig
from datagen.scene.looks import add_object, pr_materials
from datagen.specs.load import load_object

runner = CliRunner()
TINY = dict(scenes=1, views=1, width=64, height=48, objects_per_scene=(3, 3),
            clutter_per_scene=(1, 2), preset="pair", formats=["coco", "bop"])
#: off-centre principal point and fx != fy
CAM = Camera.from_fxfy(150.0, 158.0, 81.3, 57.6, 160, 120)
T_CW = inv_T(look_at(np.array([0.0, -0.001, 0.5]), np.zeros(3)))  # world +y up the image
BACKENDS = ["tiny", "egl"]


def _egl_or_skip() -> None:
    from helpers import egl_available

    if not egl_available():
        pytest.skip("EGL cannot draw here")


@pytest.fixture(scope="module", params=BACKENDS)
def drawer(request):
    if request.param == "egl":
        _egl_or_skip()
    d = PybulletDrawer(PybulletSettings(request.param))
    yield d
    d.close()


def _px(x: float, y: float) -> tuple[int, int]:
    """(row, column) of world point (x, y, 0) in CAM from T_CW."""
    p = T_CW @ np.array([x, y, 0.0, 1.0])
    u, v, _ = CAM.K @ (p[:3] / p[2])
    return int(round(v)), int(round(u))


def _floor_and_box(tag_box: int = 1) -> RecordedScene:
    sc = RecordedScene(1)
    v, f = box_mesh((0.3, 0.3, 0.01))
    sc.add(v, f, make_T(np.eye(3), np.array([0, 0, -0.01])), solid((0.7, 0.7, 0.7)))
    v, f = box_mesh((0.03, 0.04, 0.02))
    sc.add(v, f, make_T(np.eye(3), np.array([0.05, 0.02, 0.02])),
           Material((0.8, 0.2, 0.2), 0.5, 0.04), tag=tag_box, part=1)
    return sc


LIGHT = Lighting((AreaLight((0.2, 0.1, 1.0), 0.05, (1.0, 1.0, 1.0), 1.0),), (0.2, 0.2, 0.2))


# -- runs ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("pybullet")
    out = {"raycast": run_render(RenderConfig(**TINY), root / "raycast", seed=4)}
    for b in BACKENDS:
        if b == "egl":
            from helpers import egl_available

            if not egl_available():
                continue
        out[b] = run_render(RenderConfig(**TINY, renderer="pybullet",
                                         pybullet={"backend": b}),  # type: ignore[arg-type]
                            root / b, seed=4)
    return root, out


@pytest.mark.parametrize("backend", BACKENDS)
def test_labels_are_byte_identical_to_the_raycast_run(runs, backend):
    """Every file but the colour images and dataset.json is the same byte for byte: COCO
    views, BOP scene files, masks, depth, part and affordance labels (a pair scene: a PR
    view in its room and a DR view on a background)."""
    root, out = runs
    if backend not in out:
        pytest.skip("EGL cannot draw here")
    assert_same_labels(root / "raycast", root / backend)  # the colour images pybullet's


@pytest.mark.parametrize("backend", BACKENDS)
def test_manifest_records_the_backend_and_the_segmentation_check(runs, backend):
    root, out = runs
    if backend not in out:
        pytest.skip("EGL cannot draw here")
    r = out[backend]["renderer"]
    assert r == {"name": "pybullet", "backend": backend, "used": [backend], "supersample": 1,
                 "shadows": True, "pybullet_version": pybullet_drawer.pybullet_version()}
    assert json.loads((root / backend / "dataset.json").read_text())["renderer"] == r
    check = out[backend]["scenes"]["pybullet_index_agreement"]
    assert check["n"] == 2 and check["min"] > 0.99
    rec = json.loads((root / backend / ".done" / "000000.json").read_text())
    assert [v["pybullet_backend"] for v in rec["views"]] == [backend] * 2
    assert all(v["pybullet_index_agreement"] > 0.99 for v in rec["views"])
    img = cv2.imread(str(root / backend / "train_pbr" / "000000" / "rgb" / "000000.jpg"))
    assert img is not None and img.shape == (48, 64, 3) and img.std() > 5


def test_auto_is_egl_where_the_plugin_draws_and_tiny_otherwise(tmp_path):
    from helpers import egl_available

    d = PybulletDrawer(PybulletSettings("auto"))
    try:
        assert d.used == ("egl" if egl_available() else "tiny")
    finally:
        d.close()


def _cfg(tmp_path, backend: str = "tiny", **kw) -> RenderConfig:
    # nothing that needs V-HACD (a torus, some clutter): its cache is fresh per test session
    return RenderConfig(**{**TINY, "scenes": 3, "preset": "mix", "width": 48, "height": 36,
                           "clutter_per_scene": (0, 0)}, distractors_per_scene=(0, 0),
                        flying_distractors=(0, 0), renderer="pybullet",
                        pybullet={"backend": backend}, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_files_for_1_and_2_workers_and_after_a_new_drawing_process(tmp_path, monkeypatch,
                                                                         backend):
    """Colour images included: 2 workers, and a drawer that replaces its pybullet process
    before every scene, write what 1 worker writes (EGL too: each scene's bodies are drawn
    by a process whose history does not reach the pixels)."""
    if backend == "egl":
        _egl_or_skip()
    cfg = _cfg(tmp_path, backend)
    run_render(cfg, tmp_path / "one", seed=3)
    run_render(cfg, tmp_path / "two", seed=3, workers=2)
    ref = tree_digest(tmp_path / "one")
    assert tree_digest(tmp_path / "two") == ref
    monkeypatch.setattr(pybullet_drawer, "CHILD_BUDGET", 0)
    run_render(cfg, tmp_path / "fresh", seed=3)
    assert tree_digest(tmp_path / "fresh") == ref


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_killed_run_resumes_to_the_same_files_colour_included(tmp_path, monkeypatch,
                                                                backend):
    if backend == "egl":
        _egl_or_skip()
    args = ["render", "--out", "ds", "--scenes", "4", "--views", "1", "--resolution",
            "48x36", "--seed", "6", "--renderer", "pybullet", "--pybullet-backend", backend,
            "--formats", "coco,bop"]
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, [*args[:2], "ref", *args[3:]])
    assert res.exit_code == 0, res.output
    kill_and_resume(args, tmp_path / "ds", 2)
    ref, got = tree_digest(tmp_path / "ref"), tree_digest(tmp_path / "ds")
    assert got.keys() == ref.keys()
    # the command line (in dataset.json and COCO info) names its own --out
    assert [k for k in ref if ref[k] != got[k] and not k.startswith("coco/")
            and k != "dataset.json"] == []


def test_ray_backend_draws_the_same_files(tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'datagen[ray]')")
    import os

    from datagen.run.ray_backend import RayBackend

    cfg = _cfg(tmp_path)
    run_render(cfg, tmp_path / "local", seed=3)
    env = {"LP_NUM_THREADS": "1", "DATAGEN_CACHE": os.environ["DATAGEN_CACHE"]}
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             configure_logging=False, runtime_env={"env_vars": env})
    try:
        run_render(cfg, tmp_path / "ray", seed=3, backend=RayBackend())
    finally:
        ray.shutdown()
    assert tree_digest(tmp_path / "ray") == tree_digest(tmp_path / "local")


# -- what pybullet draws -----------------------------------------------------------------
def test_an_untextured_two_part_object_is_one_material(drawer, tmp_path):
    """Both parts in the spec's blue, alike (label colours differ by part: grasp and cut)."""
    model = load_object(two_part_spec(tmp_path))
    sc = RecordedScene(1)
    add_object(sc, model, make_T(np.eye(3), np.array([0, 0, 0.02])), pr_materials(model), 1)
    light = Lighting((AreaLight((0.0, 0.0, 1.0), 0.0),), (0.2, 0.2, 0.2))
    img = drawer.draw(sc, CAM, T_CW, light)
    left, right = img.rgb[_px(-0.03, 0.0)].astype(int), img.rgb[_px(0.03, 0.0)].astype(int)
    assert np.abs(left - right).max() <= 3, (left, right)
    assert left[2] > left[1] > left[0] + 40, left  # the spec's blue, lit
    parts = [p.color for p in model.parts]
    assert not np.allclose(parts[0], parts[1])  # the label colours are not what is drawn
    shaded = sc.labels(CAM, T_CW, False)
    assert index_agreement(img.object_index, shaded.tag) == 1.0


def test_an_open_bowl_seen_from_above_shows_its_inside(drawer, tmp_path):
    """pybullet culls back faces: an open mesh gets its faces both ways round."""
    model = load_object(two_part_spec(tmp_path, open_top=True))
    sc = RecordedScene(1)
    add_object(sc, model, make_T(np.eye(3), np.array([0, 0, 0.06])), pr_materials(model), 1)
    img = drawer.draw(sc, CAM, T_CW, Lighting((), (1.0, 1.0, 1.0)))
    assert img.object_index[_px(0.0, 0.0)] == 1 and img.rgb[_px(0.0, 0.0)].max() > 20


def test_a_mesh_texture_shows_up_by_its_uvs(drawer):
    """A UV-mapped texture (a mesh's map_Kd): its four quadrants where the ray caster puts
    them (OBJ's v up: the image's top at world +y)."""
    img = np.zeros((8, 8, 3), np.uint8)
    img[:4, :4], img[:4, 4:] = (255, 0, 0), (0, 255, 0)  # top left red, top right green
    img[4:, :4], img[4:, 4:] = (255, 255, 0), (0, 0, 255)  # bottom left yellow, right blue
    v = np.array([[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    sc = RecordedScene(1)
    sc.add(v, np.array([[0, 1, 2], [0, 2, 3]]), np.eye(4), textured(img, 0.9, 0.0), uv=uv,
           tag=1, part=1)
    light = Lighting((), (1.0, 1.0, 1.0), ao_strength=0.0)
    got = drawer.draw(sc, CAM, T_CW, light).rgb
    ray = sc.render(CAM, T_CW, light, np.random.default_rng(0), 1).rgb
    for x, y, want in ((-0.05, 0.05, (255, 0, 0)), (0.05, 0.05, (0, 255, 0)),
                       (-0.05, -0.05, (255, 255, 0)), (0.05, -0.05, (0, 0, 255))):
        assert np.abs(ray[_px(x, y)].astype(int) - want).max() <= 2
        colour = got[_px(x, y)].astype(int)
        assert np.argmax(colour) == np.argmax(want) and colour.max() > 150, (x, y, colour)
        assert (colour > 128).tolist() == [c > 128 for c in want], (x, y, colour)


def test_a_baked_procedural_texture_shows_up_where_the_ray_caster_draws_it(drawer):
    """A box-mapped tile material (metric coordinates, mirrored beyond the image), baked
    into a texture per scene: the grout lines and tile tones of the pybullet image
    correlate with the ray caster's (high-passed); a mirrored mapping would not."""
    sc = RecordedScene(1)
    v, f = box_mesh((0.3, 0.3, 0.01))
    mat = surface("tiles", np.random.default_rng(2), (0.6, 0.6), 600.0)
    sc.add(v, f, make_T(np.eye(3), np.array([0, 0, -0.01])), mat)
    light = Lighting((AreaLight((0, 0, 2.0), 0.05, (1, 1, 1), 1.0),), (0.3, 0.3, 0.3))
    T = inv_T(look_at(np.array([0.02, 0.1, 0.5]), np.zeros(3)))
    a = cv2.cvtColor(sc.render(CAM, T, light, np.random.default_rng(0), 1).rgb,
                     cv2.COLOR_RGB2GRAY).astype(np.float32)
    b = cv2.cvtColor(drawer.draw(sc, CAM, T, light).rgb, cv2.COLOR_RGB2GRAY)
    b = b.astype(np.float32)
    ga, gb = (x - cv2.GaussianBlur(x, (0, 0), 2) for x in (a, b))
    assert np.corrcoef(ga.ravel(), gb.ravel())[0, 1] > 0.5
    for wrong in (gb[::-1], gb[:, ::-1]):
        assert abs(np.corrcoef(ga.ravel(), wrong.ravel())[0, 1]) < 0.2


@pytest.fixture(scope="module")
def baked_box(tmp_path_factory):
    """A spec whose mesh is bake-textures' output: the bake tests' textured box seen from 8
    posed frames, its untextured mesh baked (obj_000001.obj + .mtl + .png), and the same
    spec over the untextured mesh."""
    from bake_scene import Body, box_with_uv, draw, ring, texture, write_obj, write_scene

    root = tmp_path_factory.mktemp("baked")
    V, F, uv = box_with_uv()
    box = Body(V, F, uv, texture(), T=ring(8))
    sd = write_scene(root / "data", [box], [draw([box], f) for f in range(8)])
    write_obj(root / "models" / "obj_000001.obj", V, F, uv)
    res = runner.invoke(app, ["bake-textures", str(sd), "--models", str(root / "models"),
                              "--out", str(root / "baked"), "--resolution", "256"])
    assert res.exit_code == 0, res.output
    (root / "specs").mkdir()
    (root / "specs" / "box.yaml").write_text(
        "name: box\nid: 1\nmesh: obj_000001.obj\nmaterial: {color: [0.5, 0.5, 0.5]}\n"
        "parts:\n  - {name: body, id: 1, affordance: grasp, select: rest}\n")
    return (load_object(root / "specs" / "box.yaml", [root / "baked"]),
            load_object(root / "specs" / "box.yaml", [root / "models"]))


def test_a_baked_texture_shows_up_in_the_pybullet_image(drawer, baked_box):
    """bake-textures' output found through a models folder (`--models DIR`) is drawn with
    its texture: the pybullet image's detail on the box (high-passed) correlates with the
    ray caster's; the same box without the baked texture does not."""
    baked, plain = baked_box
    assert baked.texture == "image" and plain.texture == "none"
    T = inv_T(look_at(np.array([0.12, -0.1, 0.14]), np.zeros(3)))
    light = Lighting((AreaLight((0.3, -0.3, 1.0), 0.0),), (0.4, 0.4, 0.4), ao_strength=0.0)
    grey = {}
    for name, model in (("baked", baked), ("plain", plain)):
        sc = RecordedScene(1)
        add_object(sc, model, np.eye(4), pr_materials(model), 1)
        on = ~edge_band(sc.labels(CAM, T, False).tag.astype(np.int64), 2) & \
            (sc.labels(CAM, T, False).tag == 1)
        for who, rgb in (("ray", sc.render(CAM, T, light, np.random.default_rng(0), 1).rgb),
                         ("pyb", drawer.draw(sc, CAM, T, light).rgb)):
            g = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
            grey[name, who] = (g - cv2.GaussianBlur(g, (0, 0), 2))[on]
    assert on.sum() > 3000
    # the texture's own detail: the ray caster's baked box less its plain one (the same
    # faces, edges and light; the ray caster draws creases sharp, as pybullet does)
    ray = grey["baked", "ray"] - grey["plain", "ray"]
    with_tex = np.corrcoef(ray, grey["baked", "pyb"])[0, 1]
    without = np.corrcoef(ray, grey["plain", "pyb"])[0, 1]
    assert with_tex > 0.7 and without < 0.4, (with_tex, without)  # without: face edges


def test_segmentation_agrees_with_the_rays_off_edges_and_the_check_can_fail(drawer):
    sc = _floor_and_box(tag_box=2)
    img = drawer.draw(sc, CAM, T_CW, LIGHT)
    tags = sc.labels(CAM, T_CW, False).tag
    assert set(np.unique(tags)) == {0, 2}
    off = ~edge_band(tags.astype(np.int64))
    assert np.array_equal(img.object_index[off], tags[off].astype(np.int32))
    K = CAM.K.copy()
    K[0, 2] += 2  # a principal point 2 px off
    moved = drawer.draw(sc, Camera(K, CAM.width, CAM.height), T_CW, LIGHT)
    assert index_agreement(moved.object_index, tags) < 0.999


def test_supersampling_blends_edge_pixels_and_keeps_the_rest(drawer, tmp_path):
    sc = _floor_and_box()
    d2 = PybulletDrawer(PybulletSettings(drawer.used, supersample=3))
    try:
        a, b = drawer.draw(sc, CAM, T_CW, LIGHT), d2.draw(sc, CAM, T_CW, LIGHT)
    finally:
        d2.close()
    tags = sc.labels(CAM, T_CW, False).tag
    edge = edge_band(tags.astype(np.int64))
    inner = ~edge_band(tags.astype(np.int64), 2)
    diff = np.abs(a.rgb.astype(int) - b.rgb.astype(int)).max(-1)
    assert np.median(diff[inner]) <= 2
    assert (diff[edge] > 10).mean() > 0.3  # silhouette pixels are mixtures now
    assert np.array_equal(a.object_index, b.object_index)  # the centre sample (s = 3)


def test_background_shows_where_nothing_is_drawn_in_proportion(drawer):
    sc = _floor_and_box()
    bg = np.zeros((CAM.height, CAM.width, 3), np.uint8)
    bg[..., 1] = 200
    T = inv_T(look_at(np.array([0.0, -0.9, 0.4]), np.zeros(3)))  # the floor ends in view
    img = drawer.draw(sc, CAM, T, LIGHT, background=bg)
    none = sc.labels(CAM, T, False).depth == 0
    assert none.any() and (~none).any()
    assert (img.rgb[none] == (0, 200, 0)).all()
    assert not (img.rgb[~none & ~edge_band(none.astype(np.int64))] == (0, 200, 0)).all(-1).any()


def test_fitted_light_gives_the_ray_casters_irradiance_facing_and_away(drawer):
    """A white floor lit by one light from above, no shadows: the pybullet image's linear
    pixels match the ray caster's (TinyRenderer within 6 %, EGL's fixed shading 20 %)."""
    sc = RecordedScene(1)
    v, f = box_mesh((0.4, 0.4, 0.01))
    sc.add(v, f, make_T(np.eye(3), np.array([0, 0, -0.01])), solid((0.8, 0.8, 0.8), 1.0, 0.0))
    for intensity, ambient in ((0.6, 0.15), (0.3, 0.4)):
        light = Lighting((AreaLight((0.0, 0.0, 1.5), 0.0, (1.0, 0.9, 0.8), intensity, 1.5),),
                         (ambient,) * 3, shadows=False)
        ray = (sc.render(CAM, T_CW, light, np.random.default_rng(0), 1).rgb / 255.0) ** 2.2
        got = (drawer.draw(sc, CAM, T_CW, light).rgb / 255.0) ** 2.2
        ratio = got[40:80, 50:110].reshape(-1, 3).mean(0) / \
            ray[40:80, 50:110].reshape(-1, 3).mean(0)
        tol = 0.06 if drawer.used == "tiny" else 0.2
        assert np.all(np.abs(ratio - 1) < tol), (drawer.used, ratio)


def test_one_light_from_several_keeps_their_irradiance():
    """Two lights become one: its direction between theirs, weighted by irradiance, and a
    gain (linear light) that adds up to the lights' irradiance at the centre facing it."""
    lights = Lighting((AreaLight((1.0, 0.0, 1.0), 0.1, (1, 1, 1), 1.0, 1.5),
                       AreaLight((-1.0, 0.0, 1.0), 0.1, (1, 1, 1), 0.5, 1.5)), (0.1, 0.1, 0.1))
    light, gain = fit_light(lights, np.zeros(3), egl=False)
    d = np.asarray(light.direction)
    assert d[0] > 0 and d[2] > 0 and abs(np.linalg.norm(d) - 1) < 1e-9
    one, g1 = fit_light(Lighting(lights.lights[:1], (0.1, 0.1, 0.1)), np.zeros(3), egl=False)
    assert np.allclose(one.direction, np.array([1, 0, 1]) / np.sqrt(2))
    assert np.allclose(g1, 0.1 + 1.0 * 1.5 ** 2 / 2)  # ambient + irradiance at sqrt(2) m
    assert one.ambient + one.diffuse == pytest.approx(1.0)
    assert g1[0] < gain[0] < g1[0] + 0.5 * 1.5 ** 2 / 2 + 1e-6


def test_obj_text_is_two_sided_only_when_asked():
    v, f = box_mesh((0.1, 0.1, 0.1))
    def faces(text: str) -> int:
        return sum(ln.startswith("f ") for ln in text.splitlines())

    assert faces(obj_text(v, f, None, None, False, False)) == 12
    assert faces(obj_text(v, f, None, None, False, True)) == 24


def _corners(text: str, key: str, slot: int) -> np.ndarray:
    """Each face corner's `key` ("vt", "vn") values as an OBJ's face lines index them."""
    rows = [ln.split()[1:] for ln in text.splitlines() if ln.startswith(key + " ")]
    idx = [int(c.split("/")[slot]) - 1 for ln in text.splitlines() if ln.startswith("f ")
           for c in ln.split()[1:]]
    return np.array(rows, float)[idx]


def test_obj_text_writes_each_corner_uv_and_flat_normal_once_for_the_same_corners():
    """A box-mapped mesh's corner UVs and a flat mesh's face normals repeat across faces:
    each distinct value is one line, and every face corner still gets its own value."""
    from datagen.render.recorded import box_axes

    v, f = box_mesh((0.1, 0.2, 0.3))
    a, b = box_axes(v, f)
    uv = np.stack([a, b], 1)  # (3F, 2): one per corner
    text = obj_text(v, f, None, uv, True, True)
    lines = text.splitlines()
    assert sum(ln.startswith("vt ") for ln in lines) == len(np.unique(uv, axis=0)) < len(uv)
    assert sum(ln.startswith("vn ") for ln in lines) == 2 * 6  # six face directions, both ways
    front = _corners(text, "vt", 1)[: 3 * len(f)]
    assert np.array_equal(front, np.round(uv, 6))
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    assert np.allclose(_corners(text, "vn", 2)[: 3 * len(f)], np.repeat(n, 3, 0), atol=1e-5)


def test_labels_alone_equal_what_render_gives(tmp_path):
    """RecordedScene.labels (rays through the pixel centres only) returns the very depth,
    tags, parts, albedo and specular level of ShadeScene.render: the labels of a run with
    another drawer cannot differ from the raycast run's."""
    model = load_object(two_part_spec(tmp_path))
    sc = _floor_and_box(tag_box=2)
    add_object(sc, model, make_T(np.eye(3), np.array([-0.05, 0, 0.02])), pr_materials(model), 1)
    full = sc.render(CAM, T_CW, LIGHT, np.random.default_rng(0), 2)
    for surface_too in (False, True):
        got = sc.labels(CAM, T_CW, surface_too)
        for name in ("depth", "tag", "part") + (("albedo", "specular") if surface_too else ()):
            a, b = getattr(got, name), getattr(full, name)
            assert a.dtype == b.dtype and np.array_equal(a, b), name


# -- bad input ----------------------------------------------------------------------------
@pytest.mark.parametrize("yaml_text, message", [
    ("renderer: pybullet\npybullet: {backend: 3}\n", "pybullet.backend"),
    ("renderer: pybullet\npybullet: {backend: vulkan}\n", "pybullet.backend"),
    ("renderer: pybullet\npybullet: {bogus: 1}\n", "pybullet.bogus"),
    ("renderer: pybullet\npybullet: 7\n", "pybullet"),
    ("renderer: pybullet\npybullet: {supersample: 0}\n", "pybullet.supersample"),
    ("renderer: pybullet\npybullet: {supersample: true}\n", "pybullet.supersample"),
    ("renderer: egl\n", "renderer"),
])
def test_bad_pybullet_config_is_one_line_and_exit_2(tmp_path, yaml_text, message):
    cfg = tmp_path / "scene.yaml"
    cfg.write_text(yaml_text)
    out = tmp_path / "out"
    res = runner.invoke(app, ["render", "--config", str(cfg), "--out", str(out)])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0], res.output
    assert not out.exists()


def test_an_unknown_backend_option_is_refused(tmp_path):
    out = tmp_path / "out"
    res = runner.invoke(app, ["render", "--out", str(out), "--renderer", "pybullet",
                              "--pybullet-backend", "vulkan"])
    assert res.exit_code == 2 and "vulkan" in res.output
    assert not out.exists()


def test_egl_where_it_cannot_draw_is_one_line_and_exit_2(tmp_path, monkeypatch):
    def broken(*a, **k):  # noqa: ANN002, ANN003
        raise RuntimeError("EGL renderer requested but the eglRenderer plugin failed")

    monkeypatch.setattr(pybullet_drawer, "_Child", broken)
    out = tmp_path / "out"
    res = runner.invoke(app, ["render", "--out", str(out), "--renderer", "pybullet",
                              "--pybullet-backend", "egl"])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "pybullet.backend: egl" in lines[0], res.output
    assert not out.exists()


def test_a_dead_drawing_process_is_a_clear_error(tmp_path):
    d = PybulletDrawer(PybulletSettings("tiny"))
    try:
        assert d._child is not None
        d._child.proc.kill()
        d._child.proc.wait()
        with pytest.raises(RuntimeError, match="pybullet drawing process stopped"):
            d.draw(_floor_and_box(), CAM, T_CW, LIGHT)
    finally:
        d.close()
    assert not d._tmp.exists()


def test_files_no_scene_used_lately_are_removed(tmp_path):
    from datagen.render.pybullet_scene import SceneFiles

    files = SceneFiles(tmp_path / "f", keep=2)
    first = files.placed(_floor_and_box().surfaces)
    for _ in range(2):
        sc = RecordedScene(1)
        v, f = box_mesh((0.2, 0.1, 0.05))
        sc.add(v, f, np.eye(4), solid((0.1, 0.2, 0.3)))
        files.placed(sc.surfaces)
    left = {p.name for p in (tmp_path / "f").iterdir()}
    assert not {n for p in first for n in p.files} & left and left
    shutil.rmtree(tmp_path / "f")
