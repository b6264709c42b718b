"""`datagen label-icp`: object poses for a real RGB-D capture, without clicks.

capture -> trajectory (given, or RGB-D odometry + pose graph) -> TSDF fusion -> support
plane removed -> per object an initial pose (init.yaml: a pose or point pairs; or --global:
FPFH + RANSAC hypotheses) -> multi-scale point-to-plane ICP, scene -> model -> quality
(fitness, RMSE, coverage; a fit below the thresholds is refused, nothing written) ->
T_cam_obj(frame) = T_world_cam(frame)^-1 T_world_obj (optionally polished per frame, within
bounds) -> a BOP dataset in OUT that `datagen parts-from-poses OUT` labels with masks, parts
and affordances.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictFloat

from datagen.capture.fusion import fuse, remove_support
from datagen.capture.odometry import drift_report, estimate_trajectory
from datagen.capture.outline import EdgeBand
from datagen.capture.propagate import PolishBounds, per_frame_poses
from datagen.capture.reader import Capture, read_capture, tum_lines
from datagen.capture.register import ModelCloud, from_pairs, repeatable
from datagen.capture.search import Gates, Search, register_objects
from datagen.capture.verify import FrameCache, Views
from datagen.errors import InputError
from datagen.geometry.se3 import check_pose, inv_T
from datagen.io import bop
from datagen.io.dataset import manifest_head
from datagen.io.images import write_png
from datagen.labels.raycast import RayLabeler
from datagen.labels.records import frame_record, pose_list, visib_record
from datagen.labels.view import ViewObjects, label_view
from datagen.o3d import load as load_open3d
from datagen.outdir import check_output_folder, staged_folder
from datagen.paths import atomic_write_text, link_file, read_yaml, specs_dir
from datagen.run.runner import progress
from datagen.specs.load import ObjectModel, load_named

log = logging.getLogger(__name__)

#: meshes larger than this are taken for millimetre meshes
MAX_MESH_EXTENT_M = 2.0


class IcpConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=False)

    capture: str  # absolute path
    objects: list[str] = Field(default_factory=list)  # empty only with fuse_only
    specs: str = ""  # "" = shipped part_specs/
    models: list[str] = Field(default_factory=list)
    init: str = ""  # init.yaml (absolute path), or "" with global_init
    global_init: bool = False
    voxel: float = Field(0.004, ge=0.001, le=0.05)  # TSDF voxel, metres
    per_frame: bool = False
    fuse_only: bool = False  # write the fused scene and trajectory, register nothing
    #: --per-frame: a polished pose may move at most this far from the fused one
    per_frame_max_m: float = Field(0.01, gt=0, le=0.1)
    per_frame_max_deg: float = Field(5.0, gt=0, le=45)
    min_coverage: float = Field(0.7, ge=0, le=1)
    min_fitness: float = Field(0.3, ge=0, le=1)
    #: refuse a pose where the sensor saw through more than this share of its seen surface
    max_free_space: float = Field(0.2, ge=0, le=1)
    #: refuse a pose whose silhouette lies on depth edges for less than this share
    min_silhouette: float = Field(0.5, ge=0, le=1)
    visib_delta_mm: float = Field(15.0, gt=0, le=1000)  # BOP's depth rule for mask_visib
    bop_split: str = Field("train", pattern=r"^[a-z][a-z0-9_]{0,31}$")
    sheet_frames: int = Field(12, ge=1, le=100)  # frames on the contact sheet
    #: all or nothing: one refused object refuses the run (exit 2, nothing written)
    strict: bool = False
    overwrite: bool = False  # replace what --out holds (once the run has succeeded)
    ignore_trajectory: bool = False  # estimate it even where the capture gives one


Point = tuple[StrictFloat, StrictFloat, StrictFloat]


class _Init(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    T_world_obj: list[list[StrictFloat]] | None = None  # (a boolean is not a number here)
    pairs: list[tuple[Point, Point]] | None = None


def read_init(path: Path, names: list[str]) -> dict[str, tuple[str, np.ndarray]]:
    """init.yaml: `{object name: {T_world_obj: 4x4} | {pairs: [[mesh xyz, scene xyz], ...]}}`
    (metres; world = the first camera when the capture has no trajectory)."""
    data = read_yaml(path, "init file")
    if not isinstance(data, dict):
        raise InputError("expected a mapping of object names to {T_world_obj} or {pairs}",
                         path)
    out = {}
    for name, v in data.items():
        if name not in names:
            raise InputError(f"{name!r} is not one of --objects ({', '.join(names)})", path)
        e = _Init.model_validate(v)
        if (e.T_world_obj is None) == (e.pairs is None):
            raise InputError(f"{name}: give exactly one of T_world_obj and pairs", path)
        if e.T_world_obj is not None:
            T = np.asarray(e.T_world_obj, float)
            bad = check_pose(T, tol=1e-3)
            if bad:
                raise InputError(f"{name}: T_world_obj: {bad}", path)
            out[name] = ("given", T)
        else:
            assert e.pairs is not None
            pairs = [(np.asarray(a, float), np.asarray(b, float)) for a, b in e.pairs]
            if len(pairs) < 3:
                raise InputError(f"{name}: pairs needs at least 3 (mesh point, scene point) "
                                 "pairs", path)
            src = np.array([p for p, _ in pairs])
            if np.linalg.matrix_rank(src - src.mean(0), tol=1e-4) < 2:
                raise InputError(f"{name}: the mesh points of pairs lie on a line: pick "
                                 "points that span the object", path)
            out[name] = ("pairs", from_pairs(pairs))
    return out


def sensor_edges() -> EdgeBand:
    """The band where the depth sensor loses an object at its edges: the structured-light
    model that makes `xtion` depth (datagen.scene.depth_noise: its projector's and IR
    camera's offsets and their occlusions), the sensor of YCB-Video and of Kinect v1 /
    Xtion captures."""
    from datagen.scene.depth_noise import STRUCTURED_LIGHT, shadow_band

    return EdgeBand(shadow_band, (STRUCTURED_LIGHT.projector_m, STRUCTURED_LIGHT.ir_camera_m))


def _check_models(models: list[ObjectModel]) -> None:
    for m in models:
        ext = float((m.mesh.bounds[1] - m.mesh.bounds[0]).max())
        if ext > MAX_MESH_EXTENT_M:
            raise InputError(f"object {m.name!r}: its mesh spans {ext:.1f} m: it looks like "
                             "millimetres; label-icp needs metres (set `scale: 0.001` in the "
                             "spec)", m.mesh_path)
        if ext < 0.005:
            raise InputError(f"object {m.name!r}: its mesh spans {ext * 1000:.2f} mm: wrong "
                             "units?", m.mesh_path)


def _check_depth(cap: Capture) -> dict[int, np.ndarray]:
    depth = {}
    for i in range(len(cap)):
        d = cap.read_depth(i)
        if not (d > 0).any():
            raise InputError(f"frame {i}: the depth image is empty (no measurement at all)",
                             cap.depth[i])
        depth[i] = d
    return depth


def run_label_icp(cfg: IcpConfig, out: Path, command: str = "datagen label-icp") -> dict:
    o3d = load_open3d()

    # open3d's warnings (e.g. RANSAC's "too few correspondences") are not the user's
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    t0 = time.perf_counter()
    timings: dict[str, float] = {}

    def lap(name: str) -> None:
        nonlocal t0
        t = time.perf_counter()
        timings[name] = round(t - t0, 3)
        t0 = t

    cap = read_capture(Path(cfg.capture))
    out = Path(out)
    reads = (cfg.init, cfg.specs or specs_dir(), *cfg.models, cap.models_dir)
    check_output_folder(out, inputs=tuple(Path(p) for p in reads if p), datasets=(cap.root,),
                        replace=cfg.overwrite)
    # before any fusion work: a non-empty --out without --overwrite, an unwritable one
    stage = staged_folder(out, replace=cfg.overwrite)
    if not cfg.objects and not cfg.fuse_only:
        raise InputError("name the objects in the scene with --objects (or pass --fuse-only "
                         "to write the fused scene, to pick init pairs on)")
    models: list[ObjectModel] = []
    if cfg.objects:
        dirs = [Path(p) for p in cfg.models] + ([cap.models_dir] if cap.models_dir else [])
        by_name = load_named(Path(cfg.specs) if cfg.specs else specs_dir(), cfg.objects, dirs)
        models = [by_name[n] for n in dict.fromkeys(cfg.objects)]
        _check_models(models)
        check_output_folder(out, inputs=[f for m in models for f in m.files],
                            replace=cfg.overwrite)
        if len({m.id for m in models}) != len(models):
            raise InputError("two --objects share an object id: BOP needs one id per object")
    inits = read_init(Path(cfg.init), [m.name for m in models]) if cfg.init else {}
    depth = _check_depth(cap)
    lap("read")
    edges: list = []
    if cap.trajectory is not None and not cfg.ignore_trajectory:
        poses, source = cap.trajectory, "given"
    else:
        tick, close = progress(len(cap) - 1, 0, "label-icp odometry", "frames")
        with repeatable():  # the same trajectory on every run
            poses, edges = estimate_trajectory(cap, depth, tick=tick)
        close()
        source = "estimated" if len(cap) > 1 else "single frame"
        if cap.trajectory is not None:  # --ignore-trajectory: in the given world frame,
            anchor = cap.trajectory[0] @ inv_T(poses[0])  # so init.yaml poses still apply
            poses = [anchor @ T for T in poses]
    lap("odometry")
    tick, close = progress(len(cap), 0, "label-icp fusion", "frames")
    scene = remove_support(fuse(cap, poses, cfg.voxel, depth, tick), poses)
    close()
    lap("fusion")
    clouds = [ModelCloud(m) for m in models]  # the points every ICP fits, sampled once
    tick, close = progress(len(models), 0, "label-icp registration", "objects") \
        if models and not cfg.fuse_only else (None, lambda: None)
    gates = Gates(cfg.min_coverage, cfg.min_fitness, cfg.max_free_space, cfg.min_silhouette)
    views = Views(cap, poses, FrameCache(cap, depth), scene.plane, sensor_edges())
    search = Search(views, scene.objects, gates, cfg.global_init, cfg.strict)
    with repeatable():  # the same poses on every run
        found, refused = ([], []) if cfg.fuse_only else register_objects(
            search, models, clouds, inits, tick)
    close()
    keep = [k for k, f in enumerate(found) if f is not None]
    fits = [f for f in found if f is not None]
    models, clouds = [models[k] for k in keep], [clouds[k] for k in keep]
    lap("registration")
    with repeatable():
        bounds = PolishBounds(cfg.per_frame_max_m, cfg.per_frame_max_deg) \
            if cfg.per_frame else None
        per_frame = per_frame_poses(bounds, cap, poses, fits, models, clouds, depth)
    lap("propagation")
    manifest = {
        **manifest_head(command, None), "config": cfg.model_dump(mode="json"),
        "capture": {"frames": len(cap), "layout": cap.layout, "width": cap.width,
                    "height": cap.height},
        "trajectory": {"source": source, **({} if not edges else drift_report(edges)),
                       **({"edges_file": "trajectory_edges.json"} if edges else {})},
        "support_plane": None if scene.plane is None else [float(v) for v in scene.plane],
        "objects": {f.name: {"obj_id": m.id, **f.as_dict(),
                             "T_world_obj": pose_list(f.T_world_obj)}
                    for f, m in zip(fits, models, strict=True)},
        "refused": refused,
        "files": {"bop_split": cfg.bop_split},
    }
    # --overwrite: what --out holds is swapped for the new folder only once it is complete
    with stage as tmp:
        o3d.io.write_point_cloud(tmp / "scene.ply", scene.cloud)  # type: ignore[arg-type]
        if edges:  # every edge of the estimated trajectory's pose graph, scored
            atomic_write_text(tmp / "trajectory_edges.json",
                              json.dumps([e.as_dict() for e in edges], indent=1))
        if cfg.fuse_only:
            atomic_write_text(tmp / "trajectory.txt", tum_lines(poses))
            atomic_write_text(tmp / "dataset.json", json.dumps(manifest, indent=2,
                                                               sort_keys=True))
        else:
            _write(tmp, cfg, cap, poses, models, per_frame, depth, manifest)
    lap("writing")
    manifest["run"] = {"seconds": timings}
    return manifest


def _write(out: Path, cfg: IcpConfig, cap: Capture, poses: list[np.ndarray],
           models: list[ObjectModel], per_frame: list[list[np.ndarray]], depth: dict,
           manifest: dict) -> None:
    """The BOP dataset: one scene of every frame (RGB and depth linked in place), masks by
    ray casting the fitted models and BOP's depth rule, models, camera, the manifest, the
    trajectory and a contact sheet."""
    labeler = RayLabeler()
    split = cfg.bop_split
    scene_files = bop.SceneFilesWriter(out, split, ("scene_camera", "scene_gt",
                                                    "scene_gt_info"))
    sd = bop.scene_dir(out, split, 0)
    bop_scale = cap.depth_scale * 1000.0  # BOP: mm per depth unit
    sheet = set(np.linspace(0, len(cap) - 1, min(len(cap), cfg.sheet_frames)).round()
                .astype(int).tolist())
    tiles = []
    for i in range(len(cap)):
        im_id = cap.frame_id(i)
        rgb_rel = f"{split}/000000/rgb/{im_id:06d}{cap.rgb[i].suffix.lower()}"
        link_file(out / rgb_rel, cap.rgb[i])
        link_file(sd / "depth" / f"{im_id:06d}.png", cap.depth[i])
        T_cw = inv_T(poses[i])
        Ts = [T_cw @ T for T in per_frame[i]]
        view = label_view(labeler, ViewObjects(models, Ts, cap.K, cap.width, cap.height))
        joint, labels = view.out, view.instances()
        stored_mm = np.round(depth[i] / cap.depth_scale) * bop_scale
        visib = [labeler.depth_rule_visible(lab.amodal, m, lab.T_cam_obj, cap.K, stored_mm,
                                            cfg.visib_delta_mm) if lab.amodal else lab.mask
                 for lab, m in zip(labels, models, strict=True)]
        bop.write_masks(out, split, 0, im_id, labels, write_png, visib)
        rec = frame_record(i, 0, im_id, cap.K, cap.width, cap.height, {"rgb": rgb_rel},
                           labels, bop_scale, "rle")
        rec["T_cam_world"] = pose_list(T_cw)
        for inst, lab, seen in zip(rec["instances"], labels, visib, strict=True):
            assert lab.amodal is not None
            inst["px_count_valid"] = lab.amodal.mask.count_in(depth[i] > 0)
            inst["bop_visib"] = visib_record(seen, lab)
        scene_files.add(rec)
        if i in sheet:
            tiles.append(_sheet_tile(cap.read_rgb(i), joint.instance, Ts, models, cap.K,
                                     f"frame {i}"))
    scene_files.close()
    bop.write_models(out, models)
    bop.write_camera(out, cap.K, cap.width, cap.height, bop_scale)
    atomic_write_text(out / "trajectory.txt", tum_lines(poses))
    _write_sheet(out / "contact_sheet.png", tiles)
    atomic_write_text(out / "dataset.json", json.dumps(manifest, indent=2, sort_keys=True))


def _sheet_tile(rgb: np.ndarray, instance: np.ndarray, Ts: list[np.ndarray],
                models: list[ObjectModel], K: np.ndarray, title: str) -> np.ndarray:
    """The frame with each fitted model's projection tinted and outlined, its frame drawn."""
    import cv2

    from datagen.viz import color_for, draw_axes, overlay

    masks = [instance == k + 1 for k in range(len(models))]
    pic = overlay(rgb, masks, [m.name for m in models], [color_for(m.id) for m in models],
                  alpha=0.35)
    for m, T in zip(models, Ts, strict=True):
        ext = float(np.linalg.norm(m.mesh.bounds[1] - m.mesh.bounds[0]))
        draw_axes(pic, T, K, 0.3 * ext)
    tile = cv2.resize(pic, (320, int(round(320 * rgb.shape[0] / rgb.shape[1]))),
                      interpolation=cv2.INTER_AREA)
    cv2.putText(tile, title, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3)
    cv2.putText(tile, title, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1)
    return tile


def _write_sheet(path: Path, tiles: list[np.ndarray]) -> None:
    from datagen.viz import grid

    write_png(path, grid(tiles, min(4, len(tiles)))[..., ::-1])

