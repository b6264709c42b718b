"""One scene cloud of a capture: TSDF fusion of every frame along the trajectory (open3d's
tensor `VoxelBlockGrid`), or the single frame's points when the capture has one frame; then
the dominant support plane found by RANSAC and removed with a margin, so that what remains
is the objects (their bottoms kept above the margin).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from datagen.capture.odometry import depth_limit, intrinsic, rgbd
from datagen.capture.reader import Capture
from datagen.errors import InputError
from datagen.geometry.se3 import inv_T
from datagen.o3d import load as load_open3d
from datagen.o3d import repeatable


@dataclass
class Scene:
    cloud: object  # open3d PointCloud, world frame, with normals: everything fused
    objects: object  # the same without the support plane
    plane: np.ndarray | None  # (a, b, c, d): a x + b y + c z + d = 0, normal towards the cameras


def fuse(cap: Capture, poses: list[np.ndarray], voxel: float = 0.004,
         depth: dict[int, np.ndarray] | None = None,
         tick: Callable[[], None] | None = None) -> object:
    """The fused cloud (world frame, coloured, with normals); `tick` after each frame."""
    o3d = load_open3d()

    depth = depth if depth is not None else {i: cap.read_depth(i) for i in range(len(cap))}
    dmax = depth_limit(depth[0])
    K = intrinsic(cap)
    if len(cap) == 1:
        pcd = o3d.geometry.PointCloud.create_from_rgbd_image(rgbd(cap, 0, depth[0], dmax), K,
                                                             inv_T(poses[0]))
        pcd = pcd.voxel_down_sample(voxel)
    else:  # the tensor TSDF (open3d's legacy ScalableTSDFVolume extracts nothing in 0.20)
        o3c = load_open3d().core

        grid = o3d.t.geometry.VoxelBlockGrid(
            attr_names=("tsdf", "weight", "color"),
            attr_dtypes=(o3c.float32, o3c.float32, o3c.float32),
            attr_channels=((1), (1), (3)),  # type: ignore[arg-type]
            # the CPU hash map grows as blocks are added: a small start (a 30-frame
            # tabletop capture fills ~500 blocks, a real YCB-Video clip ~150); allocating
            # 40,000 up front took 1.3 s
            voxel_size=voxel, block_resolution=16,
            block_count=1000, device=o3c.Device("CPU:0"))
        Kt = o3c.Tensor(cap.K, o3c.float64)
        for i, T in enumerate(poses):
            d = o3d.t.geometry.Image(o3c.Tensor(depth[i]))
            color = o3d.t.geometry.Image(o3c.Tensor(cap.read_rgb(i).astype(np.float32) / 255))
            ext = o3c.Tensor(inv_T(T), o3c.float64)
            blocks = grid.compute_unique_block_coordinates(d, Kt, ext, 1.0, dmax)
            grid.integrate(blocks, d, color, Kt, Kt, ext, 1.0, dmax)
            if tick is not None:
                tick()
        # a surface needs support from a few frames (open3d's default is 3), fewer in a
        # short capture
        # the points come out of the hash map's threads in a different order on every
        # run; sorted before the down-sampling (which averages them by voxel in the order
        # given), the fused cloud is the same to the bit
        pcd = _sorted(grid.extract_point_cloud(
            weight_threshold=float(min(3, max(1, len(poses) // 3)))).to_legacy(), voxel
        ).voxel_down_sample(voxel)
    if len(pcd.points) < 100:
        raise InputError(f"the fused scene has {len(pcd.points)} points: the depth images "
                         "are empty or beyond 3 m", cap.root)
    # the down-sampled voxels come out of a hash map too: sorted, the registration
    # downstream gives the same poses every time
    pcd = _sorted(pcd, voxel)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=4 * voxel, max_nn=30))
    centre = np.mean([T[:3, 3] for T in poses], axis=0)
    pcd.orient_normals_towards_camera_location(centre)
    return pcd


def _sorted(pcd, voxel: float):  # noqa: ANN001, ANN202 - open3d PointClouds
    """The cloud's points (and colours) in one order: by cell of a quarter voxel, then
    exactly (two points can share a cell)."""
    o3d = load_open3d()

    pts, cols = np.asarray(pcd.points), np.asarray(pcd.colors)
    cell = np.round(pts / (voxel / 4))
    order = np.lexsort((*pts.T[::-1], *cell.T[::-1]))
    out = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[order]))
    if len(cols) == len(pts):
        out.colors = o3d.utility.Vector3dVector(cols[order])
    return out


def remove_support(cloud, poses: list[np.ndarray], margin: float = 0.004,  # noqa: ANN001
                   threshold: float = 0.006) -> Scene:
    """The scene with its dominant plane removed: points closer to the plane than `margin`,
    or behind it (away from the cameras), go."""
    pts = np.asarray(cloud.points)
    if len(pts) < 1000:
        return Scene(cloud, cloud, None)
    o3d = load_open3d()

    # the same plane, and so the same poses, on every run: seeded, on one thread (the
    # parallel RANSAC of one seed gave three planes in 12 runs on a busy machine)
    o3d.utility.random.seed(0)
    with repeatable():
        model, inliers = cloud.segment_plane(distance_threshold=threshold, ransac_n=3,
                                             num_iterations=2000)
    plane = np.asarray(model, float)
    plane /= np.linalg.norm(plane[:3])
    centre = np.mean([T[:3, 3] for T in poses], axis=0)
    if plane[:3] @ centre + plane[3] < 0:  # the cameras are on the positive side
        plane = -plane
    if len(inliers) < 0.1 * len(pts):  # no dominant plane (a close-up of one object)
        return Scene(cloud, cloud, None)
    dist = pts @ plane[:3] + plane[3]
    keep = np.flatnonzero(dist > margin)
    return Scene(cloud, cloud.select_by_index(keep), plane)
