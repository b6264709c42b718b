"""Detail of PR backgrounds (issue 38 item 4): clutter faces (keyboard keys, covers, print),
carpet and desk laminate, sheets of paper, --textures photos on covers, surface grain."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from datagen.render import details
from datagen.render.materials import Material, solid, to_linear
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


def test_a_far_fine_texture_reads_as_its_mean_and_a_near_one_is_unchanged():
    """Box-mapped lookups are filtered to the pixel's footprint: a one-texel checker seen
    from far (a footprint of 8 texels) reads as its linear mean, not as point samples of
    black and white; up close (footprint under a texel) the lookup is the point sample it
    always was; and the grain shrinks as a pixel averages more of its cells."""
    img = np.zeros((256, 256, 3), np.uint8)
    img[(np.add.outer(np.arange(256), np.arange(256)) % 2) == 0] = 255
    m = Material((1.0, 1.0, 1.0), image=img, mapping="box", px_per_m=1000.0)
    rng = np.random.default_rng(0)
    pts = np.zeros((2000, 3), np.float32)
    pts[:, :2] = rng.uniform(-0.1, 0.1, (2000, 2))
    up = np.tile(np.array([[0, 0, 1.0]], np.float32), (2000, 1))
    point = m.albedo(pts, up, None)[:, 0]
    far = m.albedo(pts, up, None, np.full(2000, 0.008, np.float32))[:, 0]
    near = m.albedo(pts, up, None, np.full(2000, 0.0005, np.float32))[:, 0]
    assert point.std() > 0.1  # aliasing: each sample black, white or between
    assert abs(far.mean() - 0.5) < 0.02 and far.std() < 0.02
    assert np.array_equal(near, point)
    # between mip levels the lookup blends them: a footprint of 3 texels lies between 2 and 4
    mid = m.albedo(pts, up, None, np.full(2000, 0.003, np.float32))[:, 0]
    assert mid.std() < point.std()
    # each level reads the same place as level 0 (pyrDown's pixel i sits on pixel 2i): on a
    # ramp across x, a far lookup is the ramp's value where it looks, not one to the side
    ramp = np.repeat(np.repeat(np.arange(256, dtype=np.uint8)[None, :, None], 256, 0), 3, 2)
    r = Material((1.0, 1.0, 1.0), image=ramp, mapping="box", px_per_m=1000.0)
    xs = np.zeros((200, 3), np.float32)
    xs[:, 0] = np.linspace(-0.06, 0.06, 200)  # columns 68-188: away from the mirrored ends
    flat = np.tile(np.array([[0, 0, 1.0]], np.float32), (200, 1))
    want = r.albedo(xs, flat, None)[:, 0]
    for f in (0.004, 0.016, 0.032):  # levels 1, 3, 4
        got = r.albedo(xs, flat, None, np.full(200, f, np.float32))[:, 0]
        assert np.abs(got - want).max() < 0.006, (f, np.abs(got - want).max())
    grained = Material((0.5, 0.5, 0.5), grain=0.15)
    spread = [np.ptp(grained.albedo(pts, up, None, np.full(2000, f, np.float32))[:, 0])
              for f in (0.0002, 0.001, 0.004)]
    assert spread[0] > 1.9 * spread[1] > 3.8 * spread[2] * 0.95


def test_a_cover_reads_the_right_way_round_from_above():
    """Box mapping runs image rows along +y: the cover's top (its title, the image's first
    rows) must lie at +y, away from a viewer at -y, and its left at -x (not mirrored)."""
    byname = {m.name: m for m in clutter_models()}
    m = clutter_material(np.random.default_rng(5), byname["clutter_book"])
    face = details.face_image("book", np.random.default_rng(5), (0.24, 0.17), 1000.0)
    rng = np.random.default_rng(0)
    rows, cols = rng.integers(0, 170, 400), rng.integers(0, 240, 400)
    # pixel (row, col) seen from above: x = -0.12 m + col mm, y = +0.085 m - row mm
    # (the image's top is the far edge); pixel centres sit on whole pixels of the mapping
    p = np.stack([(cols - 120) / 1000, (84 - rows) / 1000, np.full(400, 0.015)], 1)
    up = np.tile(np.array([[0, 0, 1.0]]), (400, 1))
    got = m.albedo(p.astype(np.float32), up.astype(np.float32), None)
    want = to_linear(face[rows, cols])
    assert (np.abs(got - want).max(1) < 0.01).mean() > 0.95


def test_a_monitor_shows_a_screen_on_its_front_and_plastic_elsewhere():
    from datagen.scene.looks import clutter_materials, part_meshes

    byname = {m.name: m for m in clutter_models()}
    mon = byname["clutter_monitor"]
    assert [p.spec.name for p in mon.parts] == ["screen", "body"]
    screen = part_meshes(mon)[0].vertices
    assert np.ptp(screen[:, 1]) < 0.004 and np.ptp(screen[:, 0]) > 0.4  # the thin glass
    assert screen[:, 1].max() < part_meshes(mon)[1].vertices[:, 1].min() + 0.04  # in front
    lit = 0
    for seed in range(8):
        glass, body = clutter_materials(np.random.default_rng(seed), mon)
        assert glass.image is not None and body.image is None  # the body: plain plastic
        # the glass's front face, over the screen (box mapping: x across, z up)
        xs, zs = np.meshgrid(np.linspace(-0.22, 0.22, 60), np.linspace(-0.08, 0.18, 40))
        pts = np.stack([xs.ravel(), np.full(xs.size, -0.058), zs.ravel()], 1)
        front = np.tile(np.array([[0, -1.0, 0]]), (len(pts), 1))
        alb = glass.albedo(pts.astype(np.float32), front.astype(np.float32), None)
        lum = alb @ np.array([0.2126, 0.7152, 0.0722])
        if lum.std() > 0.05:  # windows, text, icons: a lit desktop
            lit += 1
        else:  # switched off: dark glass
            assert lum.mean() < 0.05, seed
    assert 4 <= lit <= 8


@pytest.mark.parametrize("mode", ["upright", "drop"])
def test_a_monitor_is_set_at_a_table_edge_facing_its_middle(mode):
    """PR placement sets it there; a DR drop stands it there too (it does not tumble)."""
    from datagen.scene.environments import draw_room
    from datagen.scene.physics import Physics, Support
    from datagen.scene.placement import place

    byname = {m.name: m for m in clutter_models()}
    mon = byname["clutter_monitor"]
    support = Support()
    for seed in range(3):
        room = draw_room(support, np.random.default_rng(seed), True)
        ph = Physics(support)
        res = place(ph, [byname["clutter_carton"]], np.random.default_rng(seed), mode,
                    clutter=[mon], table=room.table)
        ph.close()
        assert res.kept == [0], seed
        T = res.clutter[0]
        x0, y0, x1, y1 = room.table
        p = T[:2, 3]
        gaps = [p[0] - x0, x1 - p[0], p[1] - y0, y1 - p[1]]
        k = int(np.argmin(gaps))
        assert gaps[k] < 0.3, (seed, gaps)  # by an edge, not in the middle
        inward = np.array([[1, 0], [-1, 0], [0, 1], [0, -1.0]])[k]
        facing = (T[:3, :3] @ np.array([0, -1.0, 0]))[:2]  # the screen's normal
        assert facing @ inward > np.cos(np.radians(20)), seed  # turned 15 degrees at most
        assert abs(T[2, 2]) > 0.99  # standing on its foot


def test_a_carpet_is_rows_of_loops_with_the_real_carpets_contrast():
    img = details.carpet(np.random.default_rng(0), 400, 400, 1330.0)
    g = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float64)
    # YCB-Video's carpets: grey-level std / mean 0.55-0.64 in 40 px windows
    cv = np.mean([g[y:y + 40, x:x + 40].std() / g[y:y + 40, x:x + 40].mean()
                  for y in range(0, 400, 40) for x in range(0, 400, 40)])
    assert cv > 0.45, cv
    # across the rows: the loops' pitch, 4 mm times the carpet's scale (1-1.9: the two real
    # carpets' 4 and 7 mm), 5.3-10.1 px; carpets differ
    periods = []
    for seed in range(6):
        g = cv2.cvtColor(details.carpet(np.random.default_rng(seed), 400, 400, 1330.0),
                         cv2.COLOR_RGB2GRAY).astype(np.float64)
        row = g.mean(1)  # each row of loops' profile, the same for every row
        spec = np.abs(np.fft.rfft(row - row.mean()))
        periods.append(400 / (int(np.argmax(spec[30:])) + 30))
    assert all(5.0 <= p <= 10.6 for p in periods), periods
    assert max(periods) > 1.3 * min(periods), periods


def test_the_pybullet_drawer_shows_the_monitors_screen_and_labels_it_background():
    """The monitor goes through the recorded scene as every piece does: pybullet (tiny)
    draws its screen's desktop where the ray caster does, and no pixel of it is labelled."""
    from datagen.geometry.camera import Camera
    from datagen.geometry.se3 import inv_T, look_at
    from datagen.render.pybullet_drawer import PybulletDrawer, PybulletSettings
    from datagen.render.recorded import RecordedScene
    from datagen.render.shading import AreaLight, Lighting
    from datagen.scene.looks import add_object, clutter_materials

    mon = {m.name: m for m in clutter_models()}["clutter_monitor"]
    mats = next(ms for s in range(20)
                if (ms := clutter_materials(np.random.default_rng(s), mon))[0].image.std() > 40)
    sc = RecordedScene(1)
    add_object(sc, mon, np.eye(4), mats)
    cam = Camera.from_fxfy(200.0, 200.0, 80.0, 60.0, 160, 120)
    T_cw = inv_T(look_at(np.array([0.0, -0.9, 0.05]), np.array([0.0, 0.0, 0.05])))
    light = Lighting((AreaLight((0.0, -1.0, 0.8), 0.05, (1.0, 1.0, 1.0), 1.0),),
                     (0.3, 0.3, 0.3))
    ray = sc.render(cam, T_cw, light, np.random.default_rng(0), 1)
    d = PybulletDrawer(PybulletSettings("tiny"))
    try:
        img = d.draw(sc, cam, T_cw, light, 0, None).rgb
    finally:
        d.close()
    assert (ray.tag == 0).all()  # background: no labels
    screen = (slice(45, 75), slice(40, 120))  # the middle of the screen in this view
    for rgb in (ray.rgb, img):
        g = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY).astype(float)
        assert g[screen].std() > 15  # windows, text, icons
    a = cv2.cvtColor(ray.rgb, cv2.COLOR_RGB2GRAY)[screen].astype(float)
    b = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)[screen].astype(float)
    assert np.corrcoef(a.ravel(), b.ravel())[0, 1] > 0.5  # the same desktop, where it is


def test_a_plain_board_is_flat_and_a_table_kind_can_be_named():
    """The melamine board (YCB-Video's tables are plain boards and desks) has no grain or
    print: its image's pixel-scale detail is far under the painted plaster's. A role's
    kind can be named (bench/rgb_realism.py draws the real clips' board and carpet)."""
    from datagen.scene.environments import draw_room, environment_boxes
    from datagen.scene.looks import TABLES, env_materials
    from datagen.scene.physics import Support

    rng = np.random.default_rng(3)
    board = SURFACES["melamine"][0](rng, 256, 256, 600.0, None)
    painted = SURFACES["painted"][0](rng, 256, 256, 600.0, None)
    assert _lap_var(board) < 0.2 * _lap_var(painted)
    assert "melamine" in TABLES
    support = Support()
    room = draw_room(support, np.random.default_rng(4), True)
    boxes = environment_boxes(support, True, room)
    for seed in range(4):
        _, named = env_materials(boxes, True, "table", np.random.default_rng(seed),
                                 kinds={"support": "melamine", "floor": "carpet"})
        assert named["support"].startswith("melamine") and named["floor"] == "carpet"
