"""The camera trajectory of a capture without one (the world frame is the first camera):

1. frame-to-frame RGB-D odometry (open3d's hybrid photometric + geometric term, coarse to
   fine, on half-resolution images) gives each frame's first estimate;
2. point-to-plane ICP of the frame's depth points against the last few frames already
   placed (frame to model, coarse to fine) refines it: this holds the drift of pure
   frame-to-frame odometry down (measured on the sample capture: 24 mm mean camera error
   with odometry alone, under 3 mm with the refinement);
3. a pose graph of these edges plus loop edges between keyframes whose views overlap,
   optimised by Levenberg-Marquardt with inconsistent edges pruned (open3d
   `global_optimization`).

Every edge is then scored on the optimised poses: the fitness (share of the source frame's
points with a target point within 1.5 cm) and the inlier RMSE of the two frames' clouds.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from datagen.capture.reader import Capture
from datagen.errors import InputError
from datagen.geometry.se3 import inv_T
from datagen.o3d import load as load_open3d

log = logging.getLogger(__name__)

#: depth beyond this (metres) is never used
MAX_DEPTH = 3.0
#: frame clouds: every STRIDE-th pixel, normals from the depth image
STRIDE = 4
#: frames the refinement registers against
WINDOW = 5
#: ICP scales (voxel sizes, metres) of the refinement and the loop edges
ICP_VOXELS = (0.024, 0.012, 0.006)
#: edges scored within this distance (metres)
SCORE_DIST = 0.015


@dataclass
class Edge:
    source: int
    target: int
    loop: bool
    fitness: float = 0.0
    rmse: float = 0.0

    def as_dict(self) -> dict:
        return {"source": self.source, "target": self.target, "loop": self.loop,
                "fitness": round(self.fitness, 4), "rmse_mm": round(self.rmse * 1000, 3)}


def intrinsic(cap: Capture, scale: float = 1.0):  # noqa: ANN201 - PinholeCameraIntrinsic
    """open3d intrinsics of the capture, or of its images resized by `scale` (pixel centres
    at integer coordinates: c' = (c + 0.5) s - 0.5)."""
    o3d = load_open3d()

    K = cap.K
    return o3d.camera.PinholeCameraIntrinsic(
        int(round(cap.width * scale)), int(round(cap.height * scale)), K[0, 0] * scale,
        K[1, 1] * scale, (K[0, 2] + 0.5) * scale - 0.5, (K[1, 2] + 0.5) * scale - 0.5)


def rgbd(cap: Capture, i: int, depth_m: np.ndarray | None = None,
         depth_max: float = MAX_DEPTH, half: bool = False):  # noqa: ANN201 - RGBDImage
    """Frame i as an open3d RGBDImage (intensity + metric depth), optionally at half size."""
    import cv2
    o3d = load_open3d()

    d = cap.read_depth(i) if depth_m is None else depth_m
    rgb = cap.read_rgb(i)
    if half:
        size = (cap.width // 2, cap.height // 2)
        rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
        d = cv2.resize(d, size, interpolation=cv2.INTER_NEAREST)
    return o3d.geometry.RGBDImage.create_from_color_and_depth(
        o3d.geometry.Image(np.ascontiguousarray(rgb)), o3d.geometry.Image(d),
        depth_scale=1.0, depth_trunc=depth_max, convert_rgb_to_intensity=True)


def depth_limit(depth: np.ndarray) -> float:
    """How far to trust a capture's depth: 1.5 x the median of frame 0's measurements (the
    scene, not the room behind it), at most MAX_DEPTH."""
    valid = depth[depth > 0]
    return float(min(MAX_DEPTH, 1.5 * np.median(valid))) if valid.size else MAX_DEPTH


def frame_cloud(cap: Capture, depth: np.ndarray, depth_max: float,  # noqa: ANN201
                stride: int = STRIDE):
    """Frame points (camera frame) at every `stride`-th pixel, with normals: a tensor
    cloud."""
    o3d = load_open3d()
    o3c = load_open3d().core

    return o3d.t.geometry.PointCloud.create_from_depth_image(
        o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(depth))),
        o3c.Tensor(cap.K, o3c.float64), depth_scale=1.0, depth_max=depth_max, stride=stride,
        with_normals=True)


def _icp(source, target, init: np.ndarray):  # noqa: ANN001, ANN202 - tensor clouds
    o3d = load_open3d()
    o3c = load_open3d().core

    treg = o3d.t.pipelines.registration
    res = treg.multi_scale_icp(
        source, target, o3d.utility.DoubleVector(ICP_VOXELS),
        [treg.ICPConvergenceCriteria(1e-6, 1e-6, n) for n in (20, 15, 10)],
        o3d.utility.DoubleVector([2 * v for v in ICP_VOXELS]), o3c.Tensor(init),
        treg.TransformationEstimationPointToPlane())
    return res.transformation.numpy(), float(res.fitness)


def _information(source, target, T: np.ndarray) -> np.ndarray:  # noqa: ANN001
    o3d = load_open3d()

    return np.asarray(o3d.pipelines.registration.get_information_matrix_from_point_clouds(
        source.to_legacy(), target.to_legacy(), 2 * ICP_VOXELS[-1], T))


def _overlap(T_a: np.ndarray, T_b: np.ndarray) -> bool:
    """Whether two views see much of the same surfaces: optical axes within 35 degrees and
    centres within 0.4 m."""
    cos = float(T_a[:3, 2] @ T_b[:3, 2])
    return cos > 0.82 and float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3])) < 0.4


def estimate_trajectory(cap: Capture, depth: dict[int, np.ndarray] | None = None,
                        keyframe_every: int = 10, tick: Callable[[], None] | None = None
                        ) -> tuple[list[np.ndarray], list[Edge]]:
    """(T_world_cam per frame, the scored pose-graph edges); `tick` after each frame."""
    o3d = load_open3d()
    o3c = load_open3d().core

    reg = o3d.pipelines.registration
    n = len(cap)
    if n == 1:
        return [np.eye(4)], []
    depth = depth if depth is not None else {i: cap.read_depth(i) for i in range(n)}
    dmax = depth_limit(depth[0])
    K_half = intrinsic(cap, 0.5)
    option = o3d.pipelines.odometry.OdometryOption()
    option.depth_max, option.depth_diff_max = dmax, 0.03
    jac = o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm()
    clouds = [frame_cloud(cap, depth[i], dmax) for i in range(n)]
    half = [rgbd(cap, i, depth[i], dmax, half=True) for i in range(n)]
    graph = reg.PoseGraph()
    graph.nodes.append(reg.PoseGraphNode(np.eye(4)))
    poses = [np.eye(4)]
    edges: list[Edge] = []
    for i in range(1, n):
        if tick is not None:
            tick()
        ok, T_odo, _ = o3d.pipelines.odometry.compute_rgbd_odometry(
            half[i - 1], half[i], K_half, np.eye(4), jac, option)
        if not ok:  # keep moving as the last two frames did
            T_odo = inv_T(poses[-1]) @ poses[-2] if i > 1 else np.eye(4)
        guess = poses[-1] @ inv_T(T_odo)  # T_odo maps frame i-1's points into frame i
        model = clouds[i - 1].clone().transform(o3c.Tensor(poses[i - 1]))
        for j in range(max(0, i - WINDOW), i - 1):
            model = model.append(clouds[j].clone().transform(o3c.Tensor(poses[j])))
        model = model.voxel_down_sample(ICP_VOXELS[-1])
        T, fit = _icp(clouds[i], model, guess)
        if fit < 0.3:
            raise InputError(f"lost track at frame {i}: its depth overlaps the frames before "
                             f"it by {fit:.0%} only (a fast move or a gap?); give a "
                             "trajectory.txt", cap.root)
        poses.append(T)
        graph.nodes.append(reg.PoseGraphNode(T))
        rel = inv_T(T) @ poses[i - 1]  # frame i-1's points into frame i
        graph.edges.append(reg.PoseGraphEdge(i - 1, i, rel,
                                             _information(clouds[i - 1], clouds[i], rel),
                                             uncertain=False))
        edges.append(Edge(i - 1, i, False))
    keys = list(range(0, n, max(1, keyframe_every)))
    for a_k, a in enumerate(keys):
        for b in keys[a_k + 2:]:  # not neighbours: their chain is short already
            if not _overlap(poses[a], poses[b]):
                continue
            rel0 = inv_T(poses[b]) @ poses[a]
            rel, fit = _icp(clouds[a], clouds[b], rel0)
            if fit > 0.5:
                graph.edges.append(reg.PoseGraphEdge(a, b, rel,
                                                     _information(clouds[a], clouds[b], rel),
                                                     uncertain=True))
                edges.append(Edge(a, b, True))
    if any(e.loop for e in edges):
        reg.global_optimization(
            graph, reg.GlobalOptimizationLevenbergMarquardt(),
            reg.GlobalOptimizationConvergenceCriteria(),
            reg.GlobalOptimizationOption(max_correspondence_distance=2 * ICP_VOXELS[-1],
                                         edge_prune_threshold=0.25,
                                         preference_loop_closure=0.1, reference_node=0))
        poses = [np.asarray(node.pose) for node in graph.nodes]
        kept = {(e.source_node_id, e.target_node_id) for e in graph.edges}
        pruned = [e for e in edges if (e.source, e.target) not in kept]
        if pruned:
            log.info("pose graph: %d loop edges pruned as inconsistent", len(pruned))
        edges = [e for e in edges if (e.source, e.target) in kept]
    for e in edges:
        T = inv_T(poses[e.target]) @ poses[e.source]
        r = reg.evaluate_registration(clouds[e.source].to_legacy(),
                                      clouds[e.target].to_legacy(), SCORE_DIST, T)
        e.fitness, e.rmse = float(r.fitness), float(r.inlier_rmse)
    return poses, edges


def drift_report(edges: list[Edge], worst: int = 3) -> dict:
    """What the manifest says of an estimated trajectory."""
    if not edges:
        return {"edges": 0}
    fit = np.array([e.fitness for e in edges])
    rmse = np.array([e.rmse for e in edges]) * 1000
    return {"edges": len(edges), "loop_edges": sum(e.loop for e in edges),
            "fitness_min": round(float(fit.min()), 4),
            "fitness_mean": round(float(fit.mean()), 4),
            "rmse_mm_max": round(float(rmse.max()), 3),
            "rmse_mm_mean": round(float(rmse.mean()), 3),
            "worst_edges": [e.as_dict() for e in sorted(edges, key=lambda e: e.fitness)
                            [:worst]]}
