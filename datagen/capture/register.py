"""Object meshes registered to a fused scene.

- Initial pose: given (`T_world_obj`), from point pairs (>= 3 mesh point / scene point
  pairs, as LabelFusion's clicks: a least-squares rigid fit), or global: FPFH features and
  RANSAC on the scene without its support plane, several hypotheses, each refined and scored.
- Refinement: point-to-plane ICP coarse to fine (4, 2, 1 cm, 4 mm) with a Tukey robust
  kernel, fitted scene -> model on the scene points around the current pose (fitting the
  model to the partial scene drifts on small objects: most of a model is unseen).
- Quality: the ICP fitness and inlier RMSE at the finest scale, and what the frames say
  of the pose (datagen.capture.verify).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from datagen.geometry.se3 import inv_T
from datagen.o3d import load as load_open3d
from datagen.o3d import repeatable as repeatable  # (re-exported: label-icp's steps)
from datagen.specs.load import ObjectModel

SCALES = (0.04, 0.02, 0.01, 0.004)  # metres


@dataclass
class Fit:
    name: str
    T_world_obj: np.ndarray
    fitness: float
    rmse: float  # metres
    coverage: float
    init: str  # given | pairs | global
    hypotheses: int = 1
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0  # time spent finding it
    free_space: float = 0.0  # share of the seen model surface the sensor saw through
    silhouette: float = 1.0  # share of the tested silhouette on a depth edge
    colour: float | None = None  # share of points whose colour agrees across frames

    @property
    def confidence(self) -> float:
        return self.coverage * (1.0 - self.free_space) * self.silhouette

    @property
    def score(self) -> float:
        """What ranks the hypotheses: a pose must explain the scene points around it
        (fitness), be confirmed where the model should be seen (coverage), not float
        where the sensor saw through (free space) and end where the depth has an edge
        (silhouette)."""
        return self.confidence * self.fitness

    def as_dict(self) -> dict:
        return {"init": self.init, "hypotheses": self.hypotheses,
                "fitness": round(self.fitness, 4), "rmse_mm": round(self.rmse * 1000, 3),
                "coverage": round(self.coverage, 4), "free_space": round(self.free_space, 4),
                "silhouette": round(self.silhouette, 4),
                "colour": None if self.colour is None else round(self.colour, 4),
                "confidence": round(self.confidence, 4), "seconds": round(self.seconds, 3),
                "notes": self.notes}


class ModelCloud:
    """Points sampled evenly on a model's surface (object frame) with their normals, and the
    model's size."""

    def __init__(self, model: ObjectModel, n: int = 6000) -> None:
        o3d = load_open3d()
        import trimesh

        mesh = model.mesh
        quiet = logging.getLogger("trimesh")  # "only got 5707/6000 samples" is no news
        level = quiet.level
        quiet.setLevel(logging.ERROR)
        try:
            pts, faces = trimesh.sample.sample_surface_even(mesh, n, seed=0)
        finally:
            quiet.setLevel(level)
        self.points = np.asarray(pts, np.float64)
        self.normals = np.asarray(mesh.face_normals[faces], np.float64)
        self.centre = self.points.mean(0)
        self.lo, self.hi = np.asarray(mesh.bounds[0]), np.asarray(mesh.bounds[1])
        self.diameter = float(np.linalg.norm(self.hi - self.lo))
        self.spacing = float(np.sqrt(mesh.area / len(self.points)))  # metres between samples
        self.pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.points))
        self.pcd.normals = o3d.utility.Vector3dVector(self.normals)
        self._down: dict[float, object] = {}
        self._tree = None

    @property
    def tree(self):  # noqa: ANN201 - scipy cKDTree over the points, built once
        if self._tree is None:
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.points)
        return self._tree

    def down(self, voxel: float):  # noqa: ANN201 - open3d PointCloud
        if voxel not in self._down:
            self._down[voxel] = self.pcd.voxel_down_sample(voxel)
        return self._down[voxel]


def _crop(scene, mc: ModelCloud, T_world_obj: np.ndarray, margin: float):  # noqa: ANN001, ANN202
    """The scene points inside the model's bounding box at the pose, grown by `margin`."""
    pts = np.asarray(scene.points)
    T = inv_T(T_world_obj)
    local = pts @ T[:3, :3].T + T[:3, 3]
    inside = np.all((local > mc.lo - margin) & (local < mc.hi + margin), axis=1)
    return scene.select_by_index(np.flatnonzero(inside))


def refine(scene, mc: ModelCloud, T_world_obj: np.ndarray,  # noqa: ANN001 - open3d cloud
           scales: tuple[float, ...] = SCALES) -> tuple[np.ndarray, float, float]:
    """(T_world_obj, fitness, inlier RMSE) after scene -> model ICP at each scale, on the
    scene points in the model's box (grown by twice the scale). The fitness is the share of
    those points within the finest scale of the model."""
    o3d = load_open3d()

    reg = o3d.pipelines.registration
    T_ow = inv_T(T_world_obj)
    rmse = float("inf")
    for s in scales:
        crop = _crop(scene, mc, inv_T(T_ow), 2 * s).voxel_down_sample(s / 2)
        if len(crop.points) < 10:
            return inv_T(T_ow), 0.0, float("inf")
        est = reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=s))
        res = reg.registration_icp(crop, mc.down(s / 2), 1.5 * s, T_ow, est,
                                   reg.ICPConvergenceCriteria(max_iteration=40))
        T_ow, rmse = np.asarray(res.transformation), float(res.inlier_rmse)
    return inv_T(T_ow), fitness_at(scene, mc, inv_T(T_ow), scales[-1]), rmse


def fitness_at(scene, mc: ModelCloud, T_world_obj: np.ndarray,  # noqa: ANN001
               s: float) -> float:
    """The share of the scene points in the model's box (grown by `s`) within `s` of the
    model posed at T_world_obj."""
    o3d = load_open3d()

    crop = _crop(scene, mc, T_world_obj, s)
    if len(crop.points) < 10:
        return 0.0
    ev = o3d.pipelines.registration.evaluate_registration(crop, mc.down(s / 4), s,
                                                          inv_T(T_world_obj))
    return float(ev.fitness)


def overlap(mc: ModelCloud, T_world_obj: np.ndarray, other: ModelCloud,
            T_other: np.ndarray, shrink: float = 0.005) -> float:
    """The share of `mc`'s surface points (posed at T_world_obj) more than `shrink` inside
    the other posed model: behind its nearest surface point, against that point's outward
    normal. Two objects cannot fill the same space; a mug may still stand in a bowl or
    by a pitcher's handle (inside their boxes, outside their material)."""
    world = mc.points @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]
    T = inv_T(T_other)
    local = world @ T[:3, :3].T + T[:3, 3]
    near = np.flatnonzero(np.all((local > other.lo - shrink) & (local < other.hi + shrink),
                                 axis=1))
    if len(near) == 0:
        return 0.0
    _, j = other.tree.query(local[near])
    depth = ((local[near] - other.points[j]) * other.normals[j]).sum(1)
    return float((depth < -shrink).sum() / len(local))


def from_pairs(pairs: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """T_world_obj from (mesh point, scene point) pairs: the least-squares rigid fit."""
    o3d = load_open3d()

    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array([p for p, _ in pairs])))
    dst = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array([q for _, q in pairs])))
    corres = o3d.utility.Vector2iVector(np.array([[k, k] for k in range(len(pairs))]))
    est = o3d.pipelines.registration.TransformationEstimationPointToPoint()
    return np.asarray(est.compute_transformation(src, dst, corres))


def _fpfh(pcd, voxel: float):  # noqa: ANN001, ANN202
    o3d = load_open3d()

    down = pcd.voxel_down_sample(voxel)
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
    feat = o3d.pipelines.registration.compute_fpfh_feature(  # type: ignore[call-arg]
        down, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
    return down, feat


def global_hypotheses(scene, mc: ModelCloud, voxel: float = 0.005,  # noqa: ANN001
                      n: int = 6) -> list[np.ndarray]:
    """Candidate T_world_obj by FPFH feature matching and RANSAC (model -> scene), `n`
    runs with different seeds; the caller refines and scores them."""
    o3d = load_open3d()

    reg = o3d.pipelines.registration
    s_down, s_feat = _fpfh(scene, voxel)
    m_down, m_feat = _fpfh(mc.pcd, voxel)
    if len(s_down.points) < 10:
        return []
    out = []
    for k in range(n):
        o3d.utility.random.seed(k)
        res = reg.registration_ransac_based_on_feature_matching(
            m_down, s_down, m_feat, s_feat, True, 1.5 * voxel,
            reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
             reg.CorrespondenceCheckerBasedOnDistance(1.5 * voxel)],
            reg.RANSACConvergenceCriteria(100_000, 0.999))
        if res.fitness > 0:
            out.append(np.asarray(res.transformation))
    return out


def explained(scene, mc: ModelCloud, T_world_obj: np.ndarray,  # noqa: ANN001
              dist: float = 0.006):  # noqa: ANN201 - open3d PointCloud
    """The scene without the points within `dist` of the posed model (so that the next
    object's global search does not find this one again)."""
    o3d = load_open3d()

    pts = mc.points @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]
    model = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    d = np.asarray(scene.compute_point_cloud_distance(model))
    return scene.select_by_index(np.flatnonzero(d > dist))


def observable_step(scene, mc: ModelCloud, T_from: np.ndarray, T_to: np.ndarray,  # noqa: ANN001
                    dist: float = 0.004, ratio: float = 0.01) -> tuple[np.ndarray, int]:
    """The move from T_from to T_to kept only along the directions the scene constrains
    (degeneracy-aware, after Zhang, Kaess and Singh 2016): the point-to-plane normal matrix
    JᵀJ of the scene points within `dist` of the model at T_from (rotations about the model's
    centre scaled by its radius, so both halves are in metres) is decomposed, and the step's
    components along eigenvectors whose eigenvalue is below `ratio` of the largest are
    dropped. A flat spatula seen from one side, for one, cannot tell a slide along its blade
    from noise at its edges. Returns the pose and the number of directions kept (0-6)."""
    from scipy.spatial import cKDTree
    from scipy.spatial.transform import Rotation

    R0, R1 = T_from[:3, :3], T_to[:3, :3]
    c0 = R0 @ mc.centre + T_from[:3, 3]
    pts = np.asarray(_crop(scene, mc, T_from, dist).points)
    model = mc.points @ R0.T + T_from[:3, 3]
    d, j = cKDTree(model).query(pts) if len(pts) else (np.zeros(0), np.zeros(0, int))
    near = d < dist
    if near.sum() < 10:
        return T_from, 0
    r = max(mc.diameter / 2, 1e-3)
    n = mc.normals[j[near]] @ R0.T
    J = np.concatenate([np.cross(pts[near] - c0, n) / r, n], axis=1)
    ev, V = np.linalg.eigh(J.T @ J / len(J))
    dR = R1 @ R0.T
    x = np.concatenate([Rotation.from_matrix(dR).as_rotvec() * r,
                        R1 @ mc.centre + T_to[:3, 3] - c0])
    keep = ev > ratio * ev.max()
    x = V[:, keep] @ (V[:, keep].T @ x)
    R = Rotation.from_rotvec(x[:3] / r).as_matrix() @ R0
    out = np.eye(4)
    out[:3, :3] = R
    out[:3, 3] = c0 + x[3:] - R @ mc.centre
    return out, int(keep.sum())
