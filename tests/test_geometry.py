from __future__ import annotations

import numpy as np
import pytest

from datagen.geometry.camera import (
    Camera,
    depth_to_ray_distance,
    gl_projection,
    gl_view,
    pixel_rays,
    project,
    ray_lengths,
    zbuffer_to_depth,
)
from datagen.geometry.se3 import (
    R_from_quat_xyzw,
    check_pose,
    inv_T,
    look_at,
    make_T,
    quat_xyzw_from_R,
    random_rotation,
    transform_points,
)


def test_gl_projection_matches_pinhole():
    rng = np.random.default_rng(0)
    K = np.array([[500.0, 0, 301.3], [0, 530.0, 211.9], [0, 0, 1]])
    w, h, near, far = 640, 480, 0.05, 5.0
    P = gl_projection(K, w, h, near, far)
    pts = rng.uniform([-0.3, -0.2, 0.3], [0.3, 0.2, 3.0], size=(50, 3))
    uv = project(pts, K)
    clip = (P @ (gl_view(np.eye(4)) @ np.c_[pts, np.ones(len(pts))].T)).T
    ndc = clip[:, :3] / clip[:, 3:]
    # window coordinates with row 0 at the top; pixel centres at integer + 0.5 edges
    u_gl = (ndc[:, 0] + 1) / 2 * w - 0.5
    v_gl = (1 - ndc[:, 1]) / 2 * h - 0.5
    np.testing.assert_allclose(np.c_[u_gl, v_gl], uv, atol=1e-9)
    zbuf = (ndc[:, 2] + 1) / 2
    np.testing.assert_allclose(zbuffer_to_depth(zbuf, near, far), pts[:, 2], rtol=1e-9)
    # a float32 buffer (what pybullet returns) stays float32 and loses no accuracy to it:
    # same depth as float64 arithmetic on the same buffer values, to 1e-6 relative
    z32 = zbuf.astype(np.float32)
    d32 = zbuffer_to_depth(z32, near, far)
    assert d32.dtype == np.float32
    np.testing.assert_allclose(d32, zbuffer_to_depth(z32.astype(np.float64), near, far),
                               rtol=1e-6)


def test_pose_roundtrips():
    rng = np.random.default_rng(1)
    for _ in range(20):
        R = random_rotation(rng)
        T = make_T(R, rng.normal(size=3))
        assert check_pose(T) is None
        np.testing.assert_allclose(inv_T(T) @ T, np.eye(4), atol=1e-12)
        np.testing.assert_allclose(R_from_quat_xyzw(quat_xyzw_from_R(R)), R, atol=1e-12)
        p = rng.normal(size=(5, 3))
        np.testing.assert_allclose(transform_points(inv_T(T), transform_points(T, p)), p,
                                   atol=1e-12)


@pytest.mark.parametrize("bad, words", [
    (np.full((4, 4), np.nan), "NaN"),
    (make_T(np.diag([1.0, 1.0, 1.1]), [0, 0, 1]), "orthonormal"),
    (make_T(np.diag([1.0, 1.0, -1.0]), [0, 0, 1]), "orthonormal"),  # reflection
])
def test_check_pose_rejects(bad, words):
    assert words in check_pose(bad)


def test_look_at_points_camera_z_at_target():
    T_world_cam = look_at(np.array([1.0, -1.0, 0.5]), np.zeros(3))
    assert check_pose(T_world_cam) is None
    z = T_world_cam[:3, 2]
    np.testing.assert_allclose(z, -np.array([1.0, -1.0, 0.5]) / np.linalg.norm([1, -1, 0.5]))
    assert T_world_cam[2, 1] < 0  # image y (down) points down in the world


def test_scaled_camera_keeps_pixel_centres():
    cam = Camera.from_fxfy(500, 500, 319.5, 239.5, 640, 480)
    half = cam.scaled(0.5)
    assert (half.width, half.height) == (320, 240)
    assert half.K[0, 2] == pytest.approx(159.5)


def test_ray_distance_is_longer_off_axis():
    K = np.array([[100.0, 0, 9.5], [0, 100.0, 9.5], [0, 0, 1]])
    d = depth_to_ray_distance(np.ones((20, 20)), K)
    assert d[10, 10] == pytest.approx(np.linalg.norm(pixel_rays(K, 20, 20)[10, 10]))
    assert d[0, 0] > d[10, 10] >= 1.0



def test_ray_lengths_are_the_norms_of_pixel_rays_bit_for_bit():
    """ray_lengths is the fast form of |pixel_rays|: the same bits, so the depth test's
    decisions do not change with it (odd sizes, principal points outside the image)."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        w, h = (int(x) for x in rng.integers(1, 400, 2))
        K = np.array([[rng.uniform(100, 2000), 0, rng.uniform(-50, w + 50)],
                      [0, rng.uniform(100, 2000), rng.uniform(-50, h + 50)], [0, 0, 1]])
        expect = np.linalg.norm(pixel_rays(K, w, h), axis=-1)
        got = ray_lengths(K, w, h)
        assert got.shape == (h, w) and got.dtype == np.float64
        assert np.array_equal(got, expect)
