"""Detail of PR backgrounds (issue 38 item 4): clutter faces (keyboard keys, covers, print),
carpet and desk laminate, sheets of paper, --textures photos on covers, surface grain."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from datagen.render import details
from datagen.render.materials import Material, solid
from datagen.scene.looks import SURFACES, clutter_material
from datagen.scene.world import clutter_models


def _lap_var(rgb: np.ndarray) -> float:
    g = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float64)
    return float(cv2.Laplacian(g, cv2.CV_64F).var())


@pytest.mark.parametrize("kind", sorted(details.FACES))
def test_every_clutter_face_is_drawn_to_its_size_with_detail(kind):
    a = details.face_image(kind, np.random.default_rng(1), (0.2, 0.1), 1000.0)
    b = details.face_image(kind, np.random.default_rng(1), (0.2, 0.1), 1000.0)
    assert a.shape == (100, 200, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)  # from the stream alone
    # keys, print, buttons: edges, not a flat colour (a phone may be dark: its bezel)
    assert _lap_var(a) > (10 if kind == "phone" else 100), kind


def test_a_keyboard_has_rows_of_keys():
    img = details.keyboard(np.random.default_rng(0), (0.44, 0.14), 1000.0)
    g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float64)
    row = g[int(0.14 * 1000 * 0.3)]  # across the second row of keys
    # key faces and gaps alternate on the 19 mm pitch: the strongest period is 19 px
    spec = np.abs(np.fft.rfft(row - row.mean()))
    period = len(row) / max(1, int(np.argmax(spec[5:])) + 5)
    assert 17 <= period <= 21, period


def test_a_cover_takes_its_picture_from_the_users_photos():
    photo = np.zeros((64, 64, 3), np.uint8)
    photo[..., 0], photo[..., 2] = 255, 255  # pure magenta: in no procedural picture
    found = 0
    for seed in range(8):
        img = details.cover(np.random.default_rng(seed), (0.24, 0.17), 1000.0, "book", [photo])
        found += int(((img[..., 0] > 250) & (img[..., 1] < 5) & (img[..., 2] > 250)).sum() > 500)
    assert 2 <= found <= 7  # some covers, not all


def test_clutter_of_the_pr_room_is_printed_and_sized_to_its_mesh():
    byname = {m.name: m for m in clutter_models()}
    m = clutter_material(np.random.default_rng(0), byname["clutter_keyboard"])
    assert m.name == "clutter-keyboard" and m.image is not None and m.mapping == "box"
    assert m.image.shape[:2] == (140, 440)  # 0.44 x 0.14 m at 1 mm per pixel
    cable = clutter_material(np.random.default_rng(0), byname["clutter_cable"])
    assert cable.image is None and max(cable.color) - min(cable.color) < 0.05  # grey


def test_carpet_and_desk_have_pixel_scale_detail_and_sheets_lie_on_a_table():
    rng = np.random.default_rng(0)
    carpet = details.carpet(rng, 256, 256, 800.0)
    desk = details.speckled(rng, 256, 256, 1000.0)
    painted = SURFACES["painted"][0](rng, 256, 256, 100.0, None)
    assert _lap_var(carpet) > 10 * _lap_var(painted)
    assert _lap_var(desk) > 10 * _lap_var(painted)
    table = np.full((600, 600, 3), 90, np.uint8)
    laid = details.lay_sheets(table, rng, 600.0, 2)
    white = (laid.min(-1) > 200).mean()
    assert 0.05 < white < 0.5  # two A4 sheets (0.126 x 0.178 m each at 1 m = 600 px)


def test_grain_varies_the_albedo_by_cell_and_leaves_plain_materials_alone():
    pts = np.zeros((4000, 3), np.float32)
    pts[:, 0] = np.linspace(0, 0.05, 4000)  # 5 cm along x: 100 cells of 0.5 mm
    up = np.tile(np.array([[0, 0, 1.0]], np.float32), (4000, 1))
    plain = solid((0.5, 0.5, 0.5))
    grained = Material(plain.color, grain=0.15)
    a = plain.albedo(pts, up, None)[:, 0]
    b = grained.albedo(pts, up, None)[:, 0]
    assert np.ptp(a) == 0
    rel = b / a
    assert 0.85 - 1e-6 <= rel.min() and rel.max() <= 1.15 + 1e-6
    assert len(np.unique(rel)) > 80  # about one value per cell
    assert np.array_equal(b, grained.albedo(pts, up, None)[:, 0])  # no random state
