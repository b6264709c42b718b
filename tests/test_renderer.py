"""The pybullet label renderer against an independent ray caster (open3d RaycastingScene)."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest
from helpers import renderer_or_skip
from scipy import ndimage

from datagen.geometry.camera import Camera, pixel_rays
from datagen.geometry.se3 import R_from_euler_deg, make_T, transform_points
from datagen.render.pybullet_backend import Renderer
from datagen.specs.load import load_object


def raycast(cam: Camera, models, poses):
    """Brute-force reference: (instance, part, depth) by casting one ray per pixel centre."""
    scene = o3d.t.geometry.RaycastingScene()
    keys = {}
    for i, (m, T) in enumerate(zip(models, poses, strict=True)):
        for part in m.parts:
            v = transform_points(T, np.asarray(part.mesh.vertices))
            gid = scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)),
                                      o3d.core.Tensor(part.mesh.faces.astype(np.uint32)))
            keys[gid] = (i + 1, part.index + 1)
    d = pixel_rays(cam.K, cam.width, cam.height).reshape(-1, 3)
    rays = np.concatenate([np.zeros_like(d), d], axis=1).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy()
    gid = hit["geometry_ids"].numpy()
    inst = np.zeros(len(t), np.int32)
    part = np.zeros(len(t), np.int32)
    ok = np.isfinite(t)
    for g, (a, b) in keys.items():
        sel = ok & (gid == g)
        inst[sel], part[sel] = a, b
    shape = (cam.height, cam.width)
    return inst.reshape(shape), part.reshape(shape), np.where(ok, t, 0).reshape(shape)


@pytest.fixture(scope="module")
def tools(repo):
    return [load_object(repo / "part_specs" / f"{n}.yaml") for n in ("mallet", "screwdriver",
                                                                     "spatula")]


CAMERAS = [
    Camera.from_fxfy(300.0, 300.0, 159.5, 119.5, 320, 240),  # centred, square pixels
    Camera.from_fxfy(280.0, 330.0, 190.3, 101.7, 320, 240),  # off-centre, non-square pixels
    Camera.from_fxfy(420.0, 385.0, 140.0, 150.0, 300, 260),  # odd size, off-centre
]


@pytest.mark.parametrize("backend", ["tiny", "egl"])
@pytest.mark.parametrize("cam_index", range(len(CAMERAS)))
def test_render_matches_raycaster(tools, backend, cam_index):
    cam = CAMERAS[cam_index]
    r = renderer_or_skip(backend)
    poses = [make_T(R_from_euler_deg([30, 20, 10]), [0.02, -0.03, 0.55]),
             make_T(R_from_euler_deg([-10, 60, 40]), [-0.03, 0.04, 0.50]),  # in front
             make_T(R_from_euler_deg([80, -20, 0]), [0.05, 0.05, 0.70])]
    out, _ = r.render_instances(cam, tools, poses)
    ref_inst, ref_part, ref_depth = raycast(cam, tools, poses)
    r.close()
    checked = 0
    for i, m in enumerate(tools):
        for part in m.parts:
            a = (out.instance == i + 1) & (out.part == part.index + 1)
            b = (ref_inst == i + 1) & (ref_part == part.index + 1)
            if b.sum() < 30:
                continue
            iou = (a & b).sum() / (a | b).sum()
            assert iou >= 0.99 or (a ^ b).sum() <= 4, (m.name, part.name, iou)
            interior = ndimage.binary_erosion(a & b, iterations=2)
            if interior.any():
                err = np.abs(out.depth[interior] - ref_depth[interior]).max()
                assert err < 1e-3, (m.name, part.name, err)
            checked += 1
    assert checked >= 5


@pytest.mark.parametrize("backend", ["tiny", "egl"])
def test_amodal_completion_matches_rendering_each_object_alone(tools, backend):
    from datagen.labels.amodal import AmodalCompleter
    from datagen.labels.instances import Amodal

    cam = CAMERAS[1]
    r = renderer_or_skip(backend)
    poses = [make_T(R_from_euler_deg([30, 20, 10]), [0.02, -0.03, 0.55]),
             make_T(R_from_euler_deg([-10, 60, 40]), [-0.03, 0.04, 0.50]),
             make_T(R_from_euler_deg([0, 0, 30]), [-0.01, 0.0, 0.60])]
    out, alone = r.render_instances(cam, tools, poses, amodal=True)
    r.close()
    got = AmodalCompleter().complete(out, tools, poses, cam.K)
    hidden = 0
    for m, a, solo in zip(tools, got, alone, strict=True):
        ref = Amodal.from_render(solo, len(m.parts))
        hidden += ref.px - int((out.instance == tools.index(m) + 1).sum())
        assert (a.mask.full() ^ ref.mask.full()).sum() <= max(3, 0.002 * ref.px)
        assert np.abs(a.part_px - ref.part_px).max() <= max(3, 0.002 * ref.px)
        assert a.mask.bbox == ref.mask.bbox or \
            np.abs(np.subtract(a.mask.bbox, ref.mask.bbox)).max() <= 1
    assert hidden > 500  # the scene really has occlusion between the objects


def test_closing_one_egl_renderer_leaves_the_others_drawing():
    """Disconnecting an EGL client tears down the plugin's shared context (the other clients
    then return their last image forever); Renderer.close keeps it until the last one."""
    cam = Camera.from_fxfy(100.0, 100.0, 31.5, 31.5, 64, 64)
    a = renderer_or_skip("egl")
    b = renderer_or_skip("egl")
    box = a.add_box([0.1, 0.1, 0.001], make_T(np.eye(3), [0.0, 0.0, 1.0]))
    b.add_box([0.1, 0.1, 0.001], make_T(np.eye(3), [0.1, 0.0, 1.0]))

    def column(r: Renderer, uid: int) -> float:
        return float(np.argwhere(r.render(cam, np.eye(4), [uid]).instance > 0)[:, 1].mean())

    assert column(a, box) == pytest.approx(31.5, abs=0.5)
    b.close()
    a.set_pose(box, make_T(np.eye(3), [0.15, 0.0, 1.0]))
    assert column(a, box) == pytest.approx(46.5, abs=0.5)  # the new pose, not the last image
    a.close()
    c = Renderer(backend="egl")  # and a renderer made after all were closed draws too
    box = c.add_box([0.1, 0.1, 0.001], make_T(np.eye(3), [-0.15, 0.0, 1.0]))
    assert column(c, box) == pytest.approx(16.5, abs=0.5)
    c.close()


@pytest.mark.parametrize("backend", ["tiny", "egl"])
def test_light_colour_and_intensity_reach_the_image(backend):
    """EGL ignores pybullet's light colour and coefficients; Renderer applies colour (EGL)
    and intensity (both) in linear light, and several lights sum in linear light."""
    from datagen.render.lighting import Light

    cam = Camera.from_fxfy(120.0, 120.0, 39.5, 29.5, 80, 60)
    r = renderer_or_skip(backend)
    box = r.add_box([0.3, 0.3, 0.001], make_T(np.eye(3), [0.0, 0.0, 1.0]), (0.7, 0.7, 0.7, 1))
    white = Light(direction=(0.0, 0.0, -1.0))

    def lin(light) -> np.ndarray:  # noqa: ANN001 - mean linear RGB of the box
        out = r.render(cam, np.eye(4), [box], light)
        return ((out.rgb[out.instance > 0] / 255.0) ** 2.2).mean(0)

    base = lin(white)
    assert base.min() > 0.05
    half = lin(Light(direction=white.direction, intensity=0.5))
    np.testing.assert_allclose(half / base, 0.5, rtol=0.03)
    red = lin(Light(direction=white.direction, color=(1.0, 0.4, 0.4)))
    assert red[0] > 1.5 * red[1] and abs(red[1] - red[2]) < 0.01
    # the same light twice at half intensity is the light once (to 8-bit rounding)
    twice = lin([Light(direction=white.direction, intensity=0.5)] * 2)
    np.testing.assert_allclose(twice, base, rtol=0.03)
    # a neutral light leaves the rendered bytes untouched (no round trip through linear)
    raw = r._raw_render(cam, np.eye(4), white)[0][..., :3]
    assert np.array_equal(r.render(cam, np.eye(4), [box], white).rgb, raw)
    r.close()


def test_segmentation_decoding_fast_path_matches_the_general_one():
    from datagen.render import pybullet_backend as pb

    rng = np.random.default_rng(0)
    body = rng.choice([0, 1, 3, 5, 8, 12, 254, 70000], (40, 50))
    seg = (body + ((rng.integers(0, 30, body.shape) + 1) << 24)).astype(np.int32)
    drawn = rng.random(body.shape) < 0.8
    seg[~drawn] = -1
    uids = [3, 5, 254, 8, 0]
    general = pb._decode_segmentation(seg, [*uids, 70000], drawn, max_body=70000)
    assert general[0].dtype == np.int32 and (general[0] == 6).any()  # 70000 = instance 6
    seg[body == 70000] = -1  # the byte path is only taken while every body id is < 255
    fast = pb._decode_segmentation(seg, uids, drawn, max_body=254)
    assert fast[0].dtype == np.uint8 and fast[1].dtype == np.uint8
    for f, g in zip(fast, general, strict=True):
        g = np.where(general[0] == 6, 0, g)  # not drawn in the fast call
        np.testing.assert_array_equal(f, g)
    assert set(np.unique(fast[0])) == {0, 1, 2, 3, 4, 5}
    assert fast[1][fast[0] == 0].max() == 0 and fast[1][fast[0] > 0].min() >= 1


@pytest.mark.parametrize("backend", ["tiny", "egl"])
def test_an_open_mesh_is_drawn_lit_from_both_sides(backend, tmp_path):
    """An open surface (a scan, a bowl's single sheet) is drawn two-sided; its back faces
    have their own vertices with flipped normals. Shared vertices averaged every normal with
    its opposite to zero, and the YCB-Video scans were drawn black."""
    import trimesh

    from datagen.render.assets import _two_sided
    from datagen.render.lighting import Light
    from datagen.specs.load import simple_model

    bowl = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    bowl.update_faces(bowl.triangles_center[:, 2] < 0)  # the lower half: open at the top
    bowl.remove_unreferenced_vertices()
    both = _two_sided(bowl)
    assert len(both.faces) == 2 * len(bowl.faces)
    normals = np.asarray(both.vertex_normals)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(normals[len(bowl.vertices):], -normals[:len(bowl.vertices)])
    bowl.export(tmp_path / "bowl.obj")
    model = simple_model("open_bowl_test", 990, tmp_path / "bowl.obj")
    r = renderer_or_skip(backend)
    cam = Camera.from_fxfy(120.0, 120.0, 39.5, 29.5, 80, 60)
    # seen from above, into the bowl: the inside is the back of the sheet
    out, _ = r.render_instances(cam, [model], [make_T(np.eye(3), [0.0, 0.0, 0.4])],
                                Light(direction=(0.0, 0.0, -1.0)))
    inside = out.rgb[out.instance > 0]
    assert len(inside) > 200 and inside.mean() > 60, inside.mean()
    r.close()
