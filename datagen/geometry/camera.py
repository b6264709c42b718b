"""Pinhole cameras (OpenCV convention) and their exact OpenGL equivalents.

Pixel convention: OpenCV, the centre of the top-left pixel is (u, v) = (0, 0); u right, v down.
Camera frame: OpenCV, x right, y down, z forward (metres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: OpenCV camera frame -> OpenGL camera frame (x right, y up, z backward).
GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])

#: nominal colour-camera intrinsics (fx, fy, cx, cy) at the native (width, height); other
#: resolutions scale them (`preset_camera`)
CAMERA_PRESETS: dict[str, tuple[tuple[int, int], tuple[float, float, float, float]]] = {
    "realsense": ((640, 480), (615.0, 615.0, 319.5, 239.5)),  # D435 colour, 640x480
    "xtion": ((640, 480), (570.3, 570.3, 319.5, 239.5)),  # Asus Xtion PRO Live RGB
    "zed": ((1280, 720), (700.0, 700.0, 639.5, 359.5)),  # ZED 2, HD720 left camera
    # YCB-Video's first camera (videos 0-59), from its -meta.mat intrinsic_matrix
    "ycbv": ((640, 480), (1066.778, 1067.487, 312.9869, 241.3109)),
}


@dataclass(frozen=True)
class Camera:
    """Intrinsics K (3, 3) and image size in pixels."""

    K: np.ndarray
    width: int
    height: int

    @staticmethod
    def from_fxfy(fx: float, fy: float, cx: float, cy: float, width: int, height: int) -> Camera:
        return Camera(np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]), int(width), int(height))

    def scaled(self, factor: float) -> Camera:
        """The same camera at `factor` times the resolution (pixel centres kept consistent)."""
        K = self.K.copy()
        K[0, 0] *= factor
        K[1, 1] *= factor
        K[0, 2] = (K[0, 2] + 0.5) * factor - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * factor - 0.5
        return Camera(K, round(self.width * factor), round(self.height * factor))


def preset_camera(name: str, width: int, height: int) -> Camera:
    """Camera `name` of CAMERA_PRESETS at width x height: focal lengths scale with the size,
    the principal point keeps its place relative to the pixel grid."""
    (w0, h0), (fx, fy, cx, cy) = CAMERA_PRESETS[name]
    sx, sy = width / w0, height / h0
    return Camera.from_fxfy(fx * sx, fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5,
                            width, height)


def gl_projection(K: np.ndarray, width: int, height: int, near: float, far: float,
                  shift: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """OpenGL projection matrix (4, 4, row-major) that reproduces the pinhole K exactly.

    A point p_cv in the OpenCV camera frame projects to pixel (u, v) = K p_cv / z with the
    same (u, v) as the rasterizer's pixel centres, for any fx != fy and off-centre cx, cy.
    Image row 0 is the top row (as pybullet returns its buffers). `shift` (pixels, added to
    cx, cy) compensates a rasterizer that samples elsewhere than at pixel centres.
    """
    fx, fy = K[0, 0], K[1, 1]
    cx, cy = K[0, 2] + shift[0], K[1, 2] + shift[1]
    if abs(K[0, 1]) > 1e-9:
        raise ValueError("skewed intrinsics (K[0, 1] != 0) cannot be rendered")
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * fx / width
    P[0, 2] = 1.0 - 2.0 * (cx + 0.5) / width
    P[1, 1] = 2.0 * fy / height
    P[1, 2] = 2.0 * (cy + 0.5) / height - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return P


def gl_view(T_cam_world: np.ndarray) -> np.ndarray:
    """OpenGL view matrix (4, 4, row-major) for an OpenCV-frame camera pose T_cam_world."""
    return GL_FROM_CV @ T_cam_world


def to_gl_list(M: np.ndarray) -> list[float]:
    """Flatten a row-major 4x4 into the column-major 16-list pybullet expects."""
    return [float(x) for x in np.asarray(M).T.reshape(16)]


def zbuffer_to_depth(zbuf: np.ndarray, near: float, far: float) -> np.ndarray:
    """Metric z-depth (metres, along the optical axis) from a [0, 1] OpenGL depth buffer, in
    the buffer's float type.

    Written with w = 1 - z, which is exact in floating point for z >= 0.5 (everything past
    twice the near plane): the usual far - (far - near) z cancels there and loses ~0.06 mm
    at 1-3 m in float32; this form keeps float32 to ~1e-7 relative."""
    z = np.asarray(zbuf)
    if not np.issubdtype(z.dtype, np.floating):
        z = z.astype(np.float64)
    n, f, one = (np.asarray(x, z.dtype) for x in (near, far, 1.0))
    return (f * n) / (n + (f - n) * (one - z))


def project(pts_cam: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixel coordinates (N, 2) of points (N, 3) in the OpenCV camera frame."""
    uvw = pts_cam @ K.T
    return uvw[:, :2] / uvw[:, 2:3]


def pixel_rays(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """Ray directions (H, W, 3) through every pixel centre with z = 1 (so t = z-depth)."""
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    x = (u - K[0, 2]) / K[0, 0]
    y = (v - K[1, 2]) / K[1, 1]
    return np.stack([x, y, np.ones_like(x)], axis=-1)


def ray_lengths(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """|ray| (H, W) of `pixel_rays` (z = 1): sqrt(x^2 + y^2 + 1), the same floating-point
    operations as `np.linalg.norm(pixel_rays(...), axis=-1)` (so the same bits), from one
    row and one column of the grid instead of all three channels."""
    x = (np.arange(width, dtype=float) - K[0, 2]) / K[0, 0]
    y = (np.arange(height, dtype=float) - K[1, 2]) / K[1, 1]
    return np.sqrt((x * x)[None, :] + (y * y)[:, None] + 1.0)


def depth_to_ray_distance(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Distance along the viewing ray (as the BOP visibility rule uses) from z-depth (H, W)."""
    h, w = depth.shape
    return depth * ray_lengths(K, w, h)
