"""The shaded colour image of `render`: shadows, anti-aliased edges, materials (never label
colours), two-sided open meshes, textures by UV, DR materials per scene, sensor effects."""

from __future__ import annotations

import json

import cv2
import numpy as np
from helpers import two_part_spec

from datagen.geometry.camera import Camera
from datagen.geometry.se3 import make_T
from datagen.jobs.render import run_render
from datagen.render.materials import solid, textured
from datagen.render.pybullet_backend import Renderer
from datagen.render.shading import AreaLight, Lighting, ShadeScene, box_mesh, kelvin_rgb
from datagen.scene.config import RenderConfig
from datagen.scene.looks import add_object, dr_materials, pr_materials
from datagen.specs.load import load_object

#: a camera 1 m above the origin looking straight down (image x = world x, image y = -y)
CAM = Camera.from_fxfy(300, 300, 79.5, 59.5, 160, 120)
R_DOWN = np.diag([1.0, -1.0, -1.0])
T_CW = make_T(R_DOWN, -R_DOWN @ np.array([0, 0, 1.0]))


def _rc(shaded):  # noqa: ANN001, ANN202 - (rgb, coverage) of a Shaded
    return shaded.rgb, shaded.coverage


def _plane_and_cube(light_x: float) -> tuple[ShadeScene, Lighting]:
    sc = ShadeScene(2)
    v, f = box_mesh((0.5, 0.5, 0.01))
    sc.add(v, f, make_T(np.eye(3), np.array([0, 0, -0.01])), solid((0.8, 0.8, 0.8)))
    v, f = box_mesh((0.04, 0.04, 0.04))
    sc.add(v, f, make_T(np.eye(3), np.array([0, 0, 0.04])), solid((0.8, 0.8, 0.8)))
    return sc, Lighting((AreaLight((light_x, 0.0, 0.6), 0.02),), (0.1, 0.1, 0.1))


def _px(x: float, y: float) -> tuple[int, int]:
    """(row, col) of world point (x, y, 0) in CAM."""
    return int(round(59.5 - 300 * y)), int(round(79.5 + 300 * x))


def test_a_cube_casts_its_shadow_away_from_the_light():
    sc, light = _plane_and_cube(0.6)  # light over +x: the shadow falls towards -x
    rgb, cover = _rc(sc.render(CAM, T_CW, light, np.random.default_rng(0)))
    lum = rgb.mean(-1)
    far, near = lum[_px(-0.07, 0.0)], lum[_px(0.07, 0.0)]
    assert far < 0.6 * near, (far, near)
    assert abs(lum[_px(0.2, 0.15)] - near) < 0.15 * near  # open table: lit as the near side
    assert cover.min() == 1.0
    no_shadow, _ = _rc(sc.render(CAM, T_CW, Lighting(light.lights, light.ambient, shadows=False),
                             np.random.default_rng(0)))
    assert no_shadow.mean(-1)[_px(-0.07, 0.0)] > 0.9 * near


def _lum(shaded) -> np.ndarray:  # noqa: ANN001 - of a Shaded, Rec. 709 weights
    return shaded.rgb.astype(np.float64) @ np.array([0.2126, 0.7152, 0.0722])


def test_a_wide_penumbra_is_smooth():
    """Issue 38: residual noise in penumbra pixels (luminance minus its 5 x 5 mean on the
    same surface) at most 1.5 grey levels; one shadow ray per pixel left ~4."""
    sc = ShadeScene(2)
    v, f = box_mesh((0.5, 0.5, 0.01))
    sc.add(v, f, make_T(np.eye(3), np.array([0, 0, -0.01])), solid((0.8, 0.8, 0.8)))
    v, f = box_mesh((0.05, 0.05, 0.005))  # a slab 20 cm up: its shadow is all penumbra
    sc.add(v, f, make_T(np.eye(3), np.array([0, 0, 0.2])), solid((0.8, 0.8, 0.8)), tag=1)
    light = Lighting((AreaLight((0.5, 0.0, 1.0), 0.25, intensity=0.7),), (0.1, 0.1, 0.1))
    views = [sc.render(CAM, T_CW, light, np.random.default_rng(k)) for k in range(8)]
    ref = np.mean([_lum(s) for s in views], 0)
    lit = _lum(sc.render(CAM, T_CW, Lighting(light.lights, light.ambient, shadows=False),
                         np.random.default_rng(0)))
    share = ref / lit
    far = ~(cv2.dilate((views[0].tag > 0).astype(np.uint8), np.ones((9, 9), np.uint8)) > 0)
    pen = (share > 0.3) & (share < 0.9) & far  # on the plane, 4+ px from the slab
    pen[:3] = pen[-3:] = False
    pen[:, :3] = pen[:, -3:] = False
    assert pen.sum() > 1000, pen.sum()
    assert lit[pen].max() < 250  # not clipped there
    lum = _lum(views[0])
    residual = (lum - cv2.blur(lum, (5, 5), borderType=cv2.BORDER_REFLECT))[pen]
    rms = float(np.sqrt(np.mean(residual ** 2)))
    assert rms <= 1.5, rms
    assert np.abs(residual).max() < 8.0


def test_a_half_covered_edge_pixel_is_a_blend_and_labels_stay_native():
    sc = ShadeScene(2)
    v, f = box_mesh((0.5, 0.5, 0.01))
    # the box's left edge passes through the centre of column 80 (u = 79.5 + 300 x)
    sc.add(v, f, make_T(np.eye(3), np.array([0.5 + 0.5 / 300, 0, -0.01])),
           solid((1.0, 1.0, 1.0)))
    white = Lighting((), (1.0, 1.0, 1.0), ao_strength=0.0)
    for s, blended in ((1, False), (2, True), (3, True)):
        rgb, cover = _rc(sc.render(CAM, T_CW, white, np.random.default_rng(0), supersample=s))
        edge = int(rgb[60, 80, 0])
        assert rgb[60, 70, 0] == 0 and rgb[60, 90, 0] == 255
        if blended:
            assert 0.3 < cover[60, 80] < 0.7 and 60 < edge < 250, (s, edge, cover[60, 80])
        else:
            assert cover[60, 80] in (0.0, 1.0) and edge in (0, 255)


def test_an_untextured_two_part_mesh_is_drawn_in_one_material(tmp_path):
    model = load_object(two_part_spec(tmp_path, "material: {color: [0.2, 0.5, 0.8]}\n"))
    mats = pr_materials(model)
    assert mats[0].color == mats[1].color and mats[0].image is None
    sc = ShadeScene(2)
    add_object(sc, model, make_T(np.eye(3), np.array([0, 0, 0.02])), mats)
    light = Lighting((AreaLight((0.0, 0.0, 1.0), 0.0),), (0.2, 0.2, 0.2), ao_strength=0.0)
    rgb, _ = _rc(sc.render(CAM, T_CW, light, np.random.default_rng(0)))
    left, right = rgb[_px(-0.03, 0.0)].astype(int), rgb[_px(0.03, 0.0)].astype(int)
    assert np.abs(left - right).max() <= 2, (left, right)
    assert left[2] > left[0]  # blue-ish as the spec says, not a palette colour
    # pybullet's own drawing (demo, previews of shapes) uses the same material colour
    assert np.allclose(model.part_material_color(0), model.part_material_color(1))
    # DR: one random material for the whole object, new for another scene
    a = dr_materials(model, np.random.default_rng(1))
    b = dr_materials(model, np.random.default_rng(2))
    assert a[0] is a[1] and (a[0].color != b[0].color or a[0].image is not None)


def test_an_open_bowl_seen_from_above_shows_its_inside(tmp_path):
    model = load_object(two_part_spec(tmp_path, "", open_top=True))
    T = make_T(np.eye(3), np.array([0, 0, 0.06]))
    r = Renderer(backend="tiny")
    try:
        out, _ = r.render_instances(CAM, [model], [T_CW @ T])
    finally:
        r.close()
    inside = out.instance[_px(0.0, 0.0)]
    assert inside == 1  # pybullet draws the inner (back) faces: not see-through
    sc = ShadeScene(2)
    add_object(sc, model, T, pr_materials(model))
    rgb, cover = _rc(sc.render(CAM, T_CW, Lighting((), (1.0, 1.0, 1.0)), np.random.default_rng(0)))
    assert cover[_px(0.0, 0.0)] == 1.0 and rgb[_px(0.0, 0.0)].max() > 20


def test_a_texture_image_is_looked_up_by_uv():
    img = np.zeros((8, 8, 3), np.uint8)
    img[:, :4] = (255, 0, 0)  # u < 0.5 red
    img[:, 4:] = (0, 0, 255)  # u >= 0.5 blue
    img[:4, :, 1] = 255  # top of the image (v > 0.5) also green
    v = np.array([[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    sc = ShadeScene(2)
    sc.add(v, np.array([[0, 1, 2], [0, 2, 3]]), np.eye(4), textured(img), uv=uv)
    rgb, _ = _rc(sc.render(CAM, T_CW, Lighting((), (1.0, 1.0, 1.0), ao_strength=0.0),
                       np.random.default_rng(0)))
    assert tuple(rgb[_px(-0.05, -0.05)]) == (255, 0, 0)
    assert tuple(rgb[_px(0.05, -0.05)]) == (0, 0, 255)
    assert tuple(rgb[_px(-0.05, 0.05)]) == (255, 255, 0)


def test_colour_temperature():
    warm, day = kelvin_rgb(2700), kelvin_rgb(6500)
    assert warm[0] == 1.0 and warm[2] < 0.3
    assert min(day) > 0.85


def test_render_records_looks_and_is_deterministic(tmp_path):
    cfg = RenderConfig(scenes=2, views=1, width=160, height=120, objects_per_scene=(2, 2),
                       preset="dr", sensor_effects=True, flying_distractors=(1, 1))
    run_render(cfg, tmp_path / "a", seed=3)
    run_render(cfg, tmp_path / "b", seed=3, workers=2)
    rec = json.loads((tmp_path / "a" / "dataset.json").read_text())
    scenes = rec["scenes"]["scenes"]
    assert all(len(s["distractors"]) >= 1 for s in scenes)
    views = json.loads((tmp_path / "a" / "coco" / "objects.json").read_text())["images"]
    assert len(views) == 2
    for name in ("train_pbr/000000/rgb/000000.jpg", "train_pbr/000001/rgb/000000.jpg"):
        a = cv2.imread(str(tmp_path / "a" / name))
        b = cv2.imread(str(tmp_path / "b" / name))
        assert a is not None and np.array_equal(a, b), name
