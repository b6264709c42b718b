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
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictFloat

from datagen.capture.fusion import fuse, remove_support
from datagen.capture.odometry import drift_report, estimate_trajectory
from datagen.capture.reader import Capture, read_capture, tum_lines
from datagen.capture.register import (
    SCALES,
    Fit,
    ModelCloud,
    explained,
    from_pairs,
    global_hypotheses,
    observable_step,
    overlap,
    refine,
    repeatable,
)
from datagen.capture.verify import FrameCache, verify
from datagen.errors import InputError
from datagen.geometry.se3 import check_pose, inv_T
from datagen.io import bop
from datagen.io.dataset import manifest_head
from datagen.io.images import write_png
from datagen.labels.raycast import RayLabeler
from datagen.labels.records import frame_record, pose_list, visib_record
from datagen.labels.view import ViewObjects, label_view
from datagen.o3d import load as load_open3d
from datagen.paths import (
    atomic_write_text,
    check_output_folder,
    link_file,
    read_yaml,
    specs_dir,
    staged_folder,
)
from datagen.run.runner import progress
from datagen.specs.load import ObjectModel, load_named

log = logging.getLogger(__name__)

#: a hypothesis with more of its surface inside an object already placed (or the other
#: way round) is dropped
MAX_OVERLAP = 0.05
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


def _register(cfg: IcpConfig, cap: Capture, poses: list[np.ndarray], scene,  # noqa: ANN001
              models: list[ObjectModel], clouds: list[ModelCloud], inits: dict,
              depth: dict, plane: np.ndarray | None = None,
              tick: Callable[[], None] | None = None
              ) -> tuple[list[Fit | None], list[dict]]:
    """Per object its fit, or None when refused (with --strict the first refusal raises);
    and the refusals, each {name, obj_id, reason, coverage, fitness}."""
    fits: list[Fit | None] = []
    refused: list[dict] = []
    placed: list[tuple[ModelCloud, Fit]] = []  # objects may not overlap in space
    frames = FrameCache(cap, depth)  # per frame, what verification reads, once per run
    search = scene
    for k, (m, mc) in enumerate(zip(models, clouds, strict=True)):
        if tick is not None and k:  # the one before is done
            tick()
        t_obj = time.perf_counter()
        hyps: list[tuple[str, np.ndarray]] = []
        if m.name in inits:  # the guess, and the guess turned 15 degrees about each axis
            kind, T0 = inits[m.name]
            hyps += [(kind, T0)] + [(kind, _turned(T0, mc.centre, axis, sign * 15.0))
                                    for axis in range(3) for sign in (-1, 1)]
        elif cfg.global_init:
            hyps += [("global", T) for T in global_hypotheses(search, mc)]
        else:
            raise InputError(f"no initial pose for {m.name!r}: give it in --init init.yaml "
                             "or pass --global")
        best: Fit | None = None
        sym = m.spec.symmetry
        for kind, T0 in hyps:
            # a guess may be 3 cm and 20 degrees off: refine it from 4 cm and from 2 cm (at
            # 4 cm a neighbour can pull a thin object away); RANSAC's hypotheses are closer
            chains = (SCALES[1:],) if kind == "global" else (SCALES, SCALES[1:])
            for scales in chains:
                T, fit, rmse = refine(scene, mc, T0, scales)
                if sym.type == "continuous" and sym.axis is not None:
                    # the spin about the axis is unobservable: ICP's float noise turns it
                    # from run to run; keep the hypothesis' spin
                    T = keep_spin(T0, T, np.asarray(sym.axis, float),
                                  np.asarray(sym.offset, float) / 1000)
                if any(overlap(mc, T, mc2, f2.T_world_obj) > MAX_OVERLAP or
                       overlap(mc2, f2.T_world_obj, mc, T) > MAX_OVERLAP for mc2, f2 in placed):
                    continue  # inside an object already placed
                ev = verify(mc, T, cap, poses, frames, plane)
                f = Fit(m.name, T, fit, rmse, ev.coverage, kind, len(hyps),
                        free_space=ev.free_space, silhouette=ev.silhouette, colour=ev.colour)
                # ties (a bowl's spin: ICP's float noise moves it) go to the first, so
                # that a rerun picks the same pose
                if best is None or round(f.score, 3) > round(best.score, 3):
                    best = f
        if best is not None:
            best.seconds = time.perf_counter() - t_obj
        if best is None or best.coverage < cfg.min_coverage or \
                best.fitness < cfg.min_fitness or best.free_space > cfg.max_free_space or \
                best.silhouette < cfg.min_silhouette:
            got = "no hypothesis" if best is None else \
                f"coverage {best.coverage:.2f}, fitness {best.fitness:.2f}, free-space " \
                f"violations {best.free_space:.2f}, silhouette {best.silhouette:.2f}"
            reason = (f"no pose good enough to write ({got}; needed coverage >= "
                      f"{cfg.min_coverage}, fitness >= {cfg.min_fitness}, free space <= "
                      f"{cfg.max_free_space}, silhouette >= {cfg.min_silhouette})")
            if cfg.strict:
                raise InputError(f"object {m.name!r}: {reason}: is it in the scene, and is its "
                                 "initial pose near it? (--strict: nothing written)", cap.root)
            refused.append({"name": m.name, "obj_id": m.id, "reason": reason,
                            "coverage": None if best is None else round(best.coverage, 4),
                            "fitness": None if best is None else round(best.fitness, 4),
                            "free_space": None if best is None else round(best.free_space, 4),
                            "silhouette": None if best is None else round(best.silhouette, 4)})
            fits.append(None)
            continue
        if sym.type == "continuous":
            best.notes.append(f"continuous symmetry about {list(sym.axis or ())}: the spin "
                              "about that axis is unobservable (any spin fits as well)")
        elif sym.type == "discrete":
            best.notes.append(f"discrete symmetry: the pose is one of "
                              f"{len(sym.transforms) + 1} equivalent ones")
        fits.append(best)
        placed.append((mc, best))
        if cfg.global_init:
            search = explained(search, mc, best.T_world_obj)
    if tick is not None and models:
        tick()
    if models and len(refused) == len(models):
        raise InputError("no object could be registered, nothing written: " +
                         "; ".join(f"{r['name']}: {r['reason']}" for r in refused), cap.root)
    return fits, refused


def _turned(T: np.ndarray, centre: np.ndarray, axis: int, degrees: float) -> np.ndarray:
    """T_world_obj turned about the object's own `axis` through its centre."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(np.eye(3)[axis] * np.radians(degrees)).as_matrix()
    turn = np.eye(4)
    turn[:3, :3] = R
    turn[:3, 3] = centre - R @ centre
    return T @ turn


def _per_frame(cfg: IcpConfig, cap: Capture, poses: list[np.ndarray], fits: list[Fit],
               models: list[ObjectModel], clouds: list[ModelCloud],
               depth: dict) -> list[list[np.ndarray]]:
    """T_world_obj per frame and object: the fused pose, or with --per-frame the pose
    refined on that frame's depth when it stays within the bounds. For an object with a
    continuous symmetry only its axis is refined (the spin about it stays the fused one:
    the depth cannot tell it, and part frames would spin from frame to frame)."""
    o3c = load_open3d().core

    from datagen.capture.odometry import depth_limit, frame_cloud

    out = [[f.T_world_obj for f in fits] for _ in range(len(cap))]
    if not cfg.per_frame:
        return out
    dmax = depth_limit(depth[0])
    kept = [0] * len(fits)
    for i in range(len(cap)):
        pcd = frame_cloud(cap, depth[i], dmax, stride=2).transform(
            o3c.Tensor(poses[i])).to_legacy()
        for k, (fit, mc, m) in enumerate(zip(fits, clouds, models, strict=True)):
            T, fitness, _ = refine(pcd, mc, fit.T_world_obj, scales=(0.01, 0.004))
            T, _ = observable_step(pcd, mc, fit.T_world_obj, T)
            sym = m.spec.symmetry
            if sym.type == "continuous" and sym.axis is not None:
                T = keep_spin(fit.T_world_obj, T, np.asarray(sym.axis, float),
                              np.asarray(sym.offset, float) / 1000)
            dT = inv_T(fit.T_world_obj) @ T
            moved = float(np.linalg.norm(T[:3, 3] - fit.T_world_obj[:3, 3]))
            turned = float(np.degrees(rotation_angle(dT[:3, :3])))
            if fitness > 0 and moved <= cfg.per_frame_max_m and \
                    turned <= cfg.per_frame_max_deg:
                out[i][k] = T
            else:
                kept[k] += 1
    for f, n in zip(fits, kept, strict=True):
        f.notes.append(f"--per-frame: polished on each frame's depth; {n} of {len(cap)} "
                       f"frames kept the fused pose (the polish moved it more than "
                       f"{cfg.per_frame_max_m * 1000:g} mm / {cfg.per_frame_max_deg:g} deg, "
                       "or found nothing); steps along directions that frame's depth does not "
                       "constrain are dropped")
    return out


def keep_spin(T_ref: np.ndarray, T: np.ndarray, axis: np.ndarray,
              offset: np.ndarray | None = None) -> np.ndarray:
    """T with its rotation replaced by the one closest to T_ref's that carries the object's
    symmetry `axis` (through `offset`, object frame, metres) where T carries it: the
    smallest turn of T_ref's axis onto T's; the axis stays where T puts it."""
    from scipy.spatial.transform import Rotation

    a = T_ref[:3, :3] @ axis
    b = T[:3, :3] @ axis
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    c = np.cross(a, b)
    s = float(np.linalg.norm(c))
    turn = np.eye(3) if s < 1e-9 else \
        Rotation.from_rotvec(c / s * np.arctan2(s, float(a @ b))).as_matrix()
    out = np.array(T, float)
    out[:3, :3] = turn @ T_ref[:3, :3]
    if offset is not None:
        out[:3, 3] += (T[:3, :3] - out[:3, :3]) @ offset
    return out


def rotation_angle(R: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)))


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
    with repeatable():  # the same poses on every run
        found, refused = ([], []) if cfg.fuse_only else _register(
            cfg, cap, poses, scene.objects, models, clouds, inits, depth, scene.plane, tick)
    close()
    keep = [k for k, f in enumerate(found) if f is not None]
    fits = [f for f in found if f is not None]
    models, clouds = [models[k] for k in keep], [clouds[k] for k in keep]
    lap("registration")
    with repeatable():
        per_frame = _per_frame(cfg, cap, poses, fits, models, clouds, depth)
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

