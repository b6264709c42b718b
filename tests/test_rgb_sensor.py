"""The colour camera model (`--rgb-sensor`): its noise against the real Xtion's, and its
place in `render` (PR and DR, recorded per view, deterministic)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from helpers import tree_digest

from datagen.jobs.render import run_render
from datagen.scene import rgb_sensor
from datagen.scene.config import RenderConfig

K = np.array([[533.0, 0, 319.5], [0, 533.0, 239.5], [0, 0, 1]])
LUMA = np.array([0.299, 0.587, 0.114], np.float32)  # BT.601, as bench/rgb_realism.py
BINS = ((32, 96), (96, 160), (160, 224))
#: the real Xtion frames' noise as bench/rgb_realism.py measures it (10 frames of each clip
#: of ../shared/data/ycbv_real): sigma of luma minus its 5 x 5 mean in flat blocks, per
#: block luma bin, in clip 0001 (a bright room: base gain) and 0000 (a dim one: the
#: largest gain), and that residual's correlation at 1 / 2 / 4 px
REAL_SIGMA = {1.0: {(32, 96): 4.11, (96, 160): 4.38, (160, 224): 4.12},
              rgb_sensor.XTION.room_exposure_max: {(32, 96): 12.62, (96, 160): 11.44}}
REAL_CORR = {1: 0.374, 2: -0.131, 4: 0.071}


def _grey_steps() -> np.ndarray:
    """640 x 480: ten flat grey stripes, 64 px wide, from 40 to 250."""
    img = np.zeros((480, 640, 3), np.uint8)
    for i, level in enumerate(np.linspace(40, 250, 10).astype(np.uint8)):
        img[:, i * 64:(i + 1) * 64] = level
    return img


def _corr(r: np.ndarray, d: int) -> float:
    a = np.r_[r[:, :-d].ravel(), r[:-d].ravel()]
    b = np.r_[r[:, d:].ravel(), r[d:].ravel()]
    return float(np.corrcoef(a, b)[0, 1])


def test_flat_grey_noise_has_the_fitted_sigma_and_correlation():
    """Flat grey patches through `xtion` in a bright room (base gain) and a dim one (the
    largest gain): the noise per brightness and its spatial correlation are the real
    Xtion's (within 25 %), and at one gain it is flat across brightness (shot noise under
    the tone curve), as in the real frames."""
    img = _grey_steps()
    corr: dict[int, list[float]] = {d: [] for d in REAL_CORR}
    for room, real_sigma in REAL_SIGMA.items():
        sigma: dict[tuple[int, int], list[float]] = {b: [] for b in BINS}
        for k in range(6):
            state = rgb_sensor.SensorState(room, (1.0, 1.0))
            out, info = rgb_sensor.apply(img, "xtion", np.random.default_rng([5, k, 1]), K,
                                         None, state)
            assert out.shape == img.shape and out.dtype == np.uint8
            assert info["model"] == "xtion"
            assert info["analog_gain"] == min(room, rgb_sensor.XTION.ae_max_gain)
            y = out.astype(np.float32) @ LUMA
            for i in range(10):
                patch = y[200:280, i * 64 + 12:i * 64 + 52]
                if (out[200:280, i * 64 + 12:i * 64 + 52] >= 254).any():
                    continue  # clipped: no noise left to measure
                res = (patch - cv2.blur(patch, (5, 5)))[2:-2, 2:-2]
                for (lo, hi), vals in sigma.items():
                    if lo <= patch.mean() < hi:
                        vals.append(float(res.std()))
                for d, vals in corr.items():
                    vals.append(_corr(res, d))
        for b, real in real_sigma.items():
            assert len(sigma[b]) >= 6, (room, b)
            assert abs(np.mean(sigma[b]) / real - 1) < 0.25, (room, b, np.mean(sigma[b]), real)
        level = [np.mean(sigma[b]) for b in real_sigma]
        assert max(level) / min(level) < 1.33, (room, level)  # flat: no read-noise floor
    # the demosaicing's correlation of neighbours, the sharpening's negative lobe at 2 px
    # (-0.18 on flat grey, -0.16 on the bench's frames) and the positive correlation at
    # 4 px past it (0.066 here, 0.055 on the bench; a Gaussian-blurred noise gave 0.057 and
    # 0.046)
    for d in (1, 4):
        assert abs(np.mean(corr[d]) / REAL_CORR[d] - 1) < 0.25, (d, np.mean(corr[d]))
    assert abs(np.mean(corr[2]) - REAL_CORR[2]) < 0.06, np.mean(corr[2])
    assert np.mean(corr[2]) < 0 < np.mean(corr[4])


def test_the_model_is_deterministic_and_none_is_the_image_as_drawn():
    img = _grey_steps()
    state = rgb_sensor.draw_state(np.random.default_rng(1))
    a, ia = rgb_sensor.apply(img, "xtion", np.random.default_rng(2), K, None, state)
    b, ib = rgb_sensor.apply(img, "xtion", np.random.default_rng(2), K, None, state)
    assert a.tobytes() == b.tobytes() and ia == ib
    c, _ = rgb_sensor.apply(img, "xtion", np.random.default_rng(3), K, None, state)
    assert c.tobytes() != a.tobytes()
    same, info = rgb_sensor.apply(img, "none", np.random.default_rng(2), K)
    assert same is img and info is None
    with pytest.raises(ValueError, match="unknown colour sensor"):
        rgb_sensor.apply(img, "kinect", np.random.default_rng(2), K)


def test_auto_exposure_meters_the_scene():
    """The same scene drawn 4x brighter or darker gives nearly the same picture."""
    img = _grey_steps()
    state = rgb_sensor.SensorState(2.0, (1.0, 1.0))
    lin = (img / 255.0) ** 2.2
    dim = np.round(255 * (lin / 4) ** (1 / 2.2)).astype(np.uint8)
    a, ia = rgb_sensor.apply(img, "xtion", np.random.default_rng(0), K, None, state)
    b, ib = rgb_sensor.apply(dim, "xtion", np.random.default_rng(0), K, None, state)
    assert ib["exposure_gain"] > 3 * ia["exposure_gain"]
    assert abs(float(a.mean()) - float(b.mean())) < 3


def test_auto_exposure_stops_at_the_highlights():
    """A dark desk with white paper on it (15 % of the frame): lifting its mean luma to the
    target would blow out all the paper; the exposure stops where 7.7 % of the pixels clip
    (real clip 0000: mean luma 88, 0.077 clipped), so the desk stays dark. A scene without
    highlights still reaches the target."""
    h, w = 120, 160
    lin = np.full((h, w, 3), 0.004, np.float32)  # a dark desk
    lin[:, : int(0.15 * w)] = 0.05 * np.linspace(0.9, 1.0, h)[:, None, None]  # paper
    img = np.round(255 * lin ** (1 / 2.2)).astype(np.uint8)
    state = rgb_sensor.SensorState(1.0, (1.0, 1.0))
    out, info = rgb_sensor.apply(img, "xtion", np.random.default_rng(0), K, None, state)
    clipped = float((out.max(-1) >= 254).mean())
    luma = float((out.astype(np.float64) @ [0.299, 0.587, 0.114]).mean())
    assert 0.04 < clipped < 0.11, clipped
    assert luma < 125, luma  # lifted to the target, 143, without the protection
    grey = np.full((h, w, 3), 40, np.uint8)  # no highlights: the mean reaches the target
    out, _ = rgb_sensor.apply(grey, "xtion", np.random.default_rng(0), K, None, state)
    assert abs(float((out.astype(np.float64) @ [0.299, 0.587, 0.114]).mean()) - 143) < 12


def _views(out) -> list[dict]:
    return [v for p in sorted((out / ".done").glob("0*.json"))
            for v in json.loads(p.read_text())["views"]]


def test_render_applies_the_model_in_pr_and_dr_and_records_it_per_view(tmp_path):
    small = dict(scenes=1, views=2, width=160, height=120, objects_per_scene=(2, 2),
                 preset="pair", image_format="png")
    run_render(RenderConfig(**small), tmp_path / "a", seed=2)
    run_render(RenderConfig(**small), tmp_path / "b", seed=2)
    run_render(RenderConfig(**small, rgb_sensor="none"), tmp_path / "none", seed=2)
    views = _views(tmp_path / "a")
    assert {v["style"] for v in views} == {"pr", "dr"}
    for v in views:
        look = v["rgb_sensor"]
        assert look["model"] == "xtion" and look["exposure_gain"] > 0
        assert look["analog_gain"] >= 1 and len(look["white_balance"]) == 3
    assert all("rgb_sensor" not in v for v in _views(tmp_path / "none"))
    # same seed, same bytes; the camera changes the colour images and nothing else
    a, b, n = (tree_digest(tmp_path / x) for x in ("a", "b", "none"))
    assert a == b
    changed = {k for k in a if a[k] != n[k]}
    assert any("/rgb/" in k for k in changed)
    assert all("/rgb/" in k or k.startswith("dataset") for k in changed), changed


@pytest.mark.parametrize("value", ["kinect", "XTION", ""])
def test_a_bad_rgb_sensor_is_one_line_and_exit_2(value, tmp_path):
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-m", "datagen", "render", "--rgb-sensor", value,
                          "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        f"error: datagen render: Invalid value for '--rgb-sensor': {value!r} is "
        "not one of 'none', 'xtion'."]
    assert not (tmp_path / "o").exists()


def test_the_drawer_leaves_the_clipping_to_the_camera():
    """A white A4 sheet (albedo 0.95) under the objects, under PR lights: drawn at the scene's full
    light the drawn 8-bit image clips it; drawn as render draws it for the xtion camera
    (`drawn_lighting`: the exposure lowered for its lights) it does not, and for `none` the
    light is the scene's own."""
    from datagen.geometry.camera import Camera
    from datagen.geometry.se3 import inv_T, make_T
    from datagen.render.materials import solid
    from datagen.render.shading import ShadeScene, box_mesh
    from datagen.scene.lights import pr_lighting

    cam = Camera(K, 320, 240)
    eye = np.array([0.0, -0.5, 0.6])
    f = -eye / np.linalg.norm(eye)
    r = np.cross(f, [0, 0, 1.0])
    r /= np.linalg.norm(r)
    T_cam_world = inv_T(make_T(np.stack([r, np.cross(f, r), f], 1), eye))
    full, room = [], []
    for seed in range(6):
        sc = ShadeScene()
        v, fc = box_mesh((0.105, 0.15, 0.005))  # an A4 sheet under the objects
        sc.add(v, fc, make_T(np.eye(3), np.array([0, 0, -0.01])), solid((0.95, 0.95, 0.95)))
        light = pr_lighting(np.random.default_rng(seed), np.zeros(3))
        assert rgb_sensor.drawn_lighting(light, "none", np.zeros(3)) is light
        for lights, out in ((light, full),
                            (rgb_sensor.drawn_lighting(light, "xtion", np.zeros(3)), room)):
            img = sc.render(cam, T_cam_world, lights, np.random.default_rng(0), 1).rgb
            out.append(float((img.max(-1) >= 254).mean()))
    assert max(full) > 0.05, full
    assert max(room) < 0.01, room


@pytest.mark.parametrize("shape", [(480, 640), (479, 641), (7, 9), (2, 2)])
def test_bayer_demosaicing_keeps_a_flat_mosaic_flat_to_the_edges(shape):
    """The noise's demosaicing: the RGGB masks cover every pixel once, and a mosaic of one
    value demosaics to that value in all three channels, border pixels included (a border
    that repeats the edge pixel puts the wrong colour past the edge: 6.75 / 1.5 / 0.75 at a
    corner of a mosaic of 3)."""
    h, w = shape
    masks = rgb_sensor._bayer_masks(h, w)
    assert masks.shape == (3, h, w) and not masks.flags.writeable
    assert (masks.sum(0) == 1).all()
    assert masks[0, 0, 0] == 1 and masks[1, 0, 1] == 1 and masks[1, 1, 0] == 1
    assert masks[2, 1, 1] == 1
    out = rgb_sensor._demosaic(np.full((h, w), 3.0, np.float32))
    assert out.shape == (h, w, 3)
    assert np.allclose(out, 3.0, atol=1e-5)


def test_demosaiced_noise_is_unit_and_channel_correlated_at_any_size():
    """Unit variance per channel at the camera's width, a little off it, and twice it
    (the mosaic's pitch two pixels, enlarged), and at the camera's pitch the fitted
    correlation between channels (enlarging the mosaic raises R-G's to 0.86)."""
    p = rgb_sensor.XTION
    for h, w, scale in ((480, 640, 1.0), (479, 641, 641 / 640), (960, 1280, 2.0)):
        n = rgb_sensor._demosaiced_noise(np.random.default_rng(0), h, w, p, scale)
        assert n.shape == (h, w, 3) and n.dtype == np.float32
        flat = n.reshape(-1, 3)
        assert np.allclose(flat.std(0), 1.0, atol=1e-3)
        c = np.corrcoef(flat.T)
        if scale < 1.5:
            assert np.allclose([c[0, 1], c[0, 2], c[1, 2]], p.channel_corr, atol=0.02), c
        # the variance is even across the image (no band where a resize stretched it)
        cols = n[..., 1].var(0)
        assert abs(cols[: w // 4].mean() / cols[w // 3: 2 * w // 3].mean() - 1) < 0.06


@pytest.mark.parametrize("shape", [(4, 4), (480, 1), (2, 3)])
def test_a_tiny_image_goes_through_the_camera(shape):
    """Images under 8 px on a side (the exposure meters an eighth-size copy, which had no
    pixels: an OpenCV assertion and exit 1 from `render --resolution 4x4`)."""
    h, w = shape
    img = np.full((h, w, 3), 120, np.uint8)
    Ks = np.array([[533.0 * w / 640, 0, w / 2], [0, 533.0 * w / 640, h / 2], [0, 0, 1]])
    out, info = rgb_sensor.apply(img, "xtion", np.random.default_rng(0), Ks, None,
                                 rgb_sensor.SensorState(2.0, (1.0, 1.0)))
    assert out.shape == img.shape and out.dtype == np.uint8 and info["model"] == "xtion"
