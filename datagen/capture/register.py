"""Object meshes registered to a fused scene.

- Initial pose: given (`T_world_obj`), from point pairs (>= 3 mesh point / scene point
  pairs, as LabelFusion's clicks: a least-squares rigid fit), or global: FPFH features and
  RANSAC on the scene without its support plane, several hypotheses, each refined and scored.
- Refinement: point-to-plane ICP coarse to fine (4, 2, 1 cm, 4 mm) with a Tukey robust
  kernel, fitted scene -> model on the scene points around the current pose (fitting the
  model to the partial scene drifts on small objects: most of a model is unseen).
- Quality: the ICP fitness and inlier RMSE at the finest scale; the coverage: of the
  model's surface that faces a camera and is not hidden behind something nearer in that
  frame's depth, the share the measured depth confirms within 1 cm (over up to 12 frames),
  where points within 1 cm of the support plane count neither way (the table's own depth
  confirms any pose that lies in it); and the free-space violations: the share of those
  points in front of which the sensor saw nothing but *behind* which it measured a surface
  more than 1.5 cm away (the model floats where the sensor saw through: a bowl flipped or
  slid, a banana sunk into the table, an object pushed into its neighbour's place); the
  silhouette: of the model's outline where the depth agrees with the model, the share on a
  depth edge (where the real surface runs on past the outline, the pose is slid or turned
  off the object). confidence = coverage x (1 - free_space) x silhouette. Colour agreement
  across frames is measured and reported, not used (see docs/usage.md).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from datagen.capture.reader import Capture
from datagen.geometry.se3 import inv_T
from datagen.specs.load import ObjectModel

SCALES = (0.04, 0.02, 0.01, 0.004)  # metres
CONFIRM_M = 0.01  # coverage: measured depth within this of the model surface
FREE_M = 0.015  # free space: measured depth this far behind the model surface
PLANE_M = 0.01  # model points this close to the support plane are no evidence either way
COVERAGE_FRAMES = 12
EDGE_M = 0.01  # silhouette: just outside it the depth lies this far behind the model
EDGE_PX = 3  # silhouette: the ring tested outside it, pixels
COLOUR_TOL = 40.0  # colour agreement: every frame within this (0-255) of the median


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
        import open3d as o3d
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
    import open3d as o3d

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
    import open3d as o3d

    crop = _crop(scene, mc, T_world_obj, s)
    if len(crop.points) < 10:
        return 0.0
    ev = o3d.pipelines.registration.evaluate_registration(crop, mc.down(s / 4), s,
                                                          inv_T(T_world_obj))
    return float(ev.fitness)


@dataclass
class Evidence:
    """What the measured frames say about a posed model (each a share of 0-1; see the
    module docstring). `colour` is None without two frames that see the same points."""
    coverage: float = 0.0
    free_space: float = 0.0
    silhouette: float = 1.0
    colour: float | None = None


def verify(mc: ModelCloud, T_world_obj: np.ndarray, cap: Capture, poses: list[np.ndarray],
           frames_cache: FrameCache, plane: np.ndarray | None = None) -> Evidence:
    """The evidence for a pose in up to COVERAGE_FRAMES frames spread over the capture:
    of the model's surface facing some camera and not hidden behind nearer measured depth
    there, the share the measured depth confirms within CONFIRM_M (coverage) and the share
    where it measured a surface more than FREE_M *behind* the model (free space); of the
    model's silhouette where the measured depth agrees with the model, the share that lies
    on a depth edge (silhouette); of the confirmed points seen in two frames or more, the
    share whose colour agrees across those frames (colour). Model points within PLANE_M of
    the support `plane` (a, b, c, d, world) are left out of all of them."""
    n = len(cap)
    frames = sorted(set(np.linspace(0, n - 1, min(n, COVERAGE_FRAMES)).round().astype(int)))
    npts = len(mc.points)
    expected = np.zeros(npts, bool)
    confirmed = np.zeros(npts, bool)
    through = np.zeros(npts, bool)
    evidence = np.ones(npts, bool)
    if plane is not None:
        world = mc.points @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]
        evidence = np.abs(world @ plane[:3] + plane[3]) > PLANE_M
    K = cap.K
    edge_hits = edge_total = 0
    colours: list[tuple[np.ndarray, np.ndarray]] = []  # per frame: point index, colour
    for f in frames:
        fr = frames_cache.get(f)
        T = inv_T(poses[f]) @ T_world_obj
        p = mc.points @ T[:3, :3].T + T[:3, 3]
        nrm = mc.normals @ T[:3, :3].T
        z = p[:, 2]
        front = (z > 1e-3) & ((nrm * p).sum(1) < 0)
        u = np.round(K[0, 0] * p[:, 0] / np.maximum(z, 1e-6) + K[0, 2]).astype(np.int64)
        v = np.round(K[1, 1] * p[:, 1] / np.maximum(z, 1e-6) + K[1, 2]).astype(np.int64)
        inside = front & (u >= 0) & (v >= 0) & (u < cap.width) & (v < cap.height)
        d = np.zeros(len(z))
        d[inside] = fr.depth[v[inside], u[inside]]
        seen = inside & evidence & (d > 0) & (d > z - CONFIRM_M)  # not hidden by nearer stuff
        expected |= seen
        ok = seen & (np.abs(d - z) < CONFIRM_M)
        confirmed |= ok
        # seen through: the whole 7 x 7 neighbourhood measured behind the model (at its
        # silhouette the pixel next door may be the background: no evidence)
        uc, vc = u.clip(0, cap.width - 1), v.clip(0, cap.height - 1)
        through |= seen & (fr.near[vc, uc] > z + FREE_M)
        hits, total = _silhouette(mc, p, front & inside, u, v, fr, plane, poses[f], K)
        edge_hits, edge_total = edge_hits + hits, edge_total + total
        if fr.rgb is not None and ok.any():
            idx = np.flatnonzero(ok)
            colours.append((idx, fr.rgb[v[idx], u[idx]].astype(np.float32)))
    if expected.sum() < 50:  # the model is (almost) out of every view
        return Evidence(0.0, 0.0, 0.0, None)
    return Evidence(float(confirmed.sum() / expected.sum()),
                    float(through.sum() / expected.sum()),
                    1.0 if edge_total < 20 else edge_hits / edge_total,
                    _colour_agreement(colours, npts))


def _colour_agreement(colours: list[tuple[np.ndarray, np.ndarray]], n: int) -> float | None:
    """Of the points seen (and confirmed) in two frames or more, the share whose colour in
    every frame lies within COLOUR_TOL of their median colour over the frames (per channel,
    after each frame's colours are scaled to the same mean: auto exposure)."""
    if len(colours) < 2:
        return None
    stack = np.full((len(colours), n, 3), np.nan, np.float32)
    ref = np.concatenate([c for _, c in colours]).mean(0) + 1e-3
    for k, (idx, c) in enumerate(colours):
        stack[k, idx] = c * (ref / (c.mean(0) + 1e-3))
    count = np.isfinite(stack[..., 0]).sum(0)
    multi = count >= 2
    if multi.sum() < 50:
        return None
    s = stack[:, multi]
    med = np.nanmedian(s, axis=0)
    dev = np.nanmax(np.abs(s - med).max(-1), axis=0)
    return float((dev < COLOUR_TOL).mean())


def _silhouette(mc: ModelCloud, p: np.ndarray, vis: np.ndarray, u: np.ndarray,
                v: np.ndarray, fr: Frame, plane: np.ndarray | None, T_world_cam: np.ndarray,
                K: np.ndarray) -> tuple[int, int]:
    """(on an edge, tested) along the model's silhouette in one frame, drawn from its posed
    surface points (splatted at their spacing, closed, holes filled). Tested are the
    silhouette pixels where the measured depth agrees with the model's. Just outside (2 to
    EDGE_PX + 1 px), the depth is the object's edge where it is missing or lies more than
    EDGE_M behind the model; an occluder where nearer; the contact line where it is on the
    support plane (an object resting on the table has no depth edge there); else the
    measured surface runs on at the model's depth. A tested pixel is on an edge with an edge
    within EDGE_PX + 1 px, and counts against the pose where only surface running on lies
    there (no occluder, no contact): the real object reaches beyond the model's outline,
    a pose slid or turned off it."""
    import cv2

    if vis.sum() < 20:
        return 0, 0
    h, w = fr.depth.shape
    uu, vv, zz = u[vis], v[vis], p[vis, 2]
    pad = 2 * EDGE_PX + 16
    x0, y0 = max(int(uu.min()) - pad, 0), max(int(vv.min()) - pad, 0)
    x1, y1 = min(int(uu.max()) + pad + 1, w), min(int(vv.max()) + pad + 1, h)
    zbuf = np.full((y1 - y0, x1 - x0), np.float32(1e6), np.float32)
    np.minimum.at(zbuf, (vv - y0, uu - x0), zz.astype(np.float32))
    # splat radius: the sample spacing in pixels at the nearest depth
    r = int(np.clip(np.ceil(K[0, 0] * mc.spacing / max(float(zz.min()), 1e-3)), 1, 15))
    ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    splat = np.asarray(cv2.erode(np.asarray(cv2.dilate((zbuf < 1e5).astype(np.uint8), ker)),
                                 ker))
    outlines, _ = cv2.findContours(splat, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    mask = np.zeros_like(splat)
    cv2.drawContours(mask, outlines, -1, 1, thickness=-1)
    # the model's depth carried outwards: the nearest model depth within the ring's reach
    reach = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * (r + EDGE_PX) + 3,) * 2)
    zm_img = np.asarray(cv2.erode(zbuf, reach))
    sq = np.ones((3, 3), np.uint8)
    ring = np.asarray(cv2.dilate(mask, sq, iterations=EDGE_PX + 1)).astype(bool) & \
        ~np.asarray(cv2.dilate(mask, sq, iterations=1)).astype(bool)
    ry, rx = np.nonzero(ring & (zm_img < 1e5))
    zm, d = zm_img[ry, rx], fr.depth[ry + y0, rx + x0]
    edge = (d <= 0) | (d > zm + EDGE_M)  # the object's edge: a hole or the background
    moot = (d > 0) & (d < zm - EDGE_M)  # an occluder in front: no evidence
    runs_on = ~edge & ~moot
    if plane is not None and runs_on.any():  # the contact line with the table
        ray = np.stack([(rx + x0 - K[0, 2]) / K[0, 0], (ry + y0 - K[1, 2]) / K[1, 1],
                        np.ones(len(rx))], 1) * d[:, None]
        world = ray @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
        contact = runs_on & (np.abs(world @ plane[:3] + plane[3]) <= 1.5 * PLANE_M)
        moot |= contact
        runs_on &= ~contact

    def near(sel: np.ndarray) -> np.ndarray:
        m = np.zeros_like(mask)
        m[ry[sel], rx[sel]] = 1
        return np.asarray(cv2.dilate(m, sq, iterations=EDGE_PX + 1)).astype(bool)

    # the silhouette pixels where the measured depth agrees with the model's
    contour = mask.astype(bool) & ~np.asarray(cv2.erode(mask, sq)).astype(bool)
    cy, cx = np.nonzero(contour)
    dc = fr.depth[cy + y0, cx + x0]
    seen = (dc > 0) & (np.abs(dc - zm_img[cy, cx]) < CONFIRM_M)
    cy, cx = cy[seen], cx[seen]
    hit = near(edge)[cy, cx]
    miss = ~hit & near(runs_on)[cy, cx] & ~near(moot)[cy, cx]
    return int(hit.sum()), int(hit.sum() + miss.sum())


@dataclass
class Frame:
    depth: np.ndarray  # metres
    near: np.ndarray  # the nearest depth within 3 px (missing counts as far)
    rgb: np.ndarray | None


class FrameCache:
    """Per frame of a capture, what verify() reads: depth, its neighbourhood minimum, its
    and the colour image, computed once per run."""

    def __init__(self, cap: Capture, depth: dict[int, np.ndarray], colour: bool = True):
        self.cap, self.depth, self.colour = cap, depth, colour
        self._frames: dict[int, Frame] = {}

    def get(self, f: int) -> Frame:
        if f not in self._frames:
            if f not in self.depth:
                self.depth[f] = self.cap.read_depth(f)
            d = self.depth[f]
            self._frames[f] = Frame(d, _min_filter(d, 3),
                                    self.cap.read_rgb(f) if self.colour else None)
        return self._frames[f]


def _min_filter(depth: np.ndarray, r: int) -> np.ndarray:
    """The nearest measurement within r pixels (missing depth counts as far)."""
    import cv2

    d = np.where(depth > 0, depth, np.float32(1e6)).astype(np.float32)
    return cv2.erode(d, np.ones((2 * r + 1, 2 * r + 1), np.uint8))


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
    import open3d as o3d

    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array([p for p, _ in pairs])))
    dst = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array([q for _, q in pairs])))
    corres = o3d.utility.Vector2iVector(np.array([[k, k] for k in range(len(pairs))]))
    est = o3d.pipelines.registration.TransformationEstimationPointToPoint()
    return np.asarray(est.compute_transformation(src, dst, corres))


def _fpfh(pcd, voxel: float):  # noqa: ANN001, ANN202
    import open3d as o3d

    down = pcd.voxel_down_sample(voxel)
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
    feat = o3d.pipelines.registration.compute_fpfh_feature(  # type: ignore[call-arg]
        down, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
    return down, feat


def global_hypotheses(scene, mc: ModelCloud, voxel: float = 0.005,  # noqa: ANN001
                      n: int = 6) -> list[np.ndarray]:
    """Candidate T_world_obj by FPFH feature matching and RANSAC (model -> scene), `n`
    runs with different seeds; the caller refines and scores them."""
    import open3d as o3d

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
    import open3d as o3d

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
