"""`datagen sample-dataset`: a small dataset in YCB-Video or BOP layout, rendered from meshes.

Objects float at known random poses in front of the camera and a box that has no model in
the dataset (an unmodelled occluder, like a hand) covers part of one object in every frame.
The dataset's own visible masks (-label.png / mask_visib) include that occlusion, so a
correct parts-from-poses must remove the occluded pixels from the part masks.

Written so that tests, the benchmark and newcomers can run `parts-from-poses` without
downloading YCB-Video. BOP models are written in millimetres with their origin at the
bounding-box minimum corner — a different frame from the spec's mesh, as BOP ycbv models
differ from the YCB-Video ones by a translation — and the poses are changed to match.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from datagen.errors import InputError
from datagen.geometry.camera import Camera, preset_camera
from datagen.geometry.se3 import make_T, random_rotation
from datagen.io import bop
from datagen.io.images import depth_png, write_png
from datagen.labels.amodal import AmodalCompleter
from datagen.labels.records import bop_box
from datagen.labels.view import ViewObjects, label_view
from datagen.limits import check_image_size
from datagen.masks import tight_box
from datagen.outdir import check_output_folder, mark_output, staged_folder
from datagen.paths import atomic_write_bytes, atomic_write_text, meshes_dir, specs_dir
from datagen.render.lighting import Light
from datagen.render.pybullet_backend import Renderer
from datagen.run.runner import progress
from datagen.run.seeds import Streams
from datagen.specs.load import ObjectModel, load_named, simple_model

Layout = Literal["ycbv", "bop"]
DEFAULT_OBJECTS = ["mallet", "spatula", "screwdriver"]
YCBV_FACTOR_DEPTH = 10000.0  # YCB-Video depth PNG: metres = value / factor_depth
BOP_DEPTH_SCALE = 0.1  # BOP depth PNG: mm = value x depth_scale


@dataclass
class SampleTruth:
    """What the generator knows and the dataset files do not say directly (for tests)."""

    occluder: dict[str, np.ndarray] = field(default_factory=dict)  # frame key -> bool mask
    T_cam_obj: dict[str, list[np.ndarray]] = field(default_factory=dict)  # spec-mesh frame
    objects: dict[str, list[str]] = field(default_factory=dict)  # frame key -> spec names
    bop_offset: dict[str, np.ndarray] = field(default_factory=dict)  # name -> c (m)


def _occluder_model() -> ObjectModel:
    return simple_model("occluder", 999, meshes_dir() / "distractors" / "box.obj")


def _poses(rng: np.random.Generator, cam: Camera, n: int,
           distance: tuple[float, float]) -> list[np.ndarray]:
    out = []
    for k in range(n):
        z = rng.uniform(*distance)
        u = (0.25 + 0.5 * (k + rng.uniform(0.2, 0.8)) / n) * cam.width
        v = rng.uniform(0.35, 0.65) * cam.height
        t = np.array([(u - cam.K[0, 2]) / cam.K[0, 0] * z, (v - cam.K[1, 2]) / cam.K[1, 1] * z, z])
        out.append(make_T(random_rotation(rng), t))
    return out


def _occluder_pose(rng: np.random.Generator, target: np.ndarray) -> np.ndarray:
    """In front of the target object, at 60 % of its distance, shifted so it covers a part."""
    t = target[:3, 3] * 0.6 + np.r_[rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), 0]
    return make_T(random_rotation(rng), t)


def make_sample(out: Path, layout: Layout, objects: list[str] | None = None, scenes: int = 2,
                frames_per_scene: int = 3, seed: int = 0, width: int = 640, height: int = 480,
                specs: Path | None = None, models_dirs: list[Path] | None = None,
                renderer: str = "auto", distance: tuple[float, float] = (0.5, 0.75),
                overwrite: bool = False) -> SampleTruth:
    """Write the dataset into `out` (new or empty; with `overwrite`, what it holds is
    replaced once the new one is complete); return the truth."""
    out = Path(out)
    folder = Path(specs) if specs else specs_dir()
    check_output_folder(out, (folder, *(models_dirs or [])), replace=overwrite)
    stage = staged_folder(out, replace=overwrite)  # a non-empty --out is refused here
    if not 1 <= scenes * frames_per_scene <= 100_000 or seed < 0:
        raise InputError("sample-dataset makes 1 to 100,000 frames from a seed >= 0")
    check_image_size(width, height)
    names = objects or list(DEFAULT_OBJECTS)
    by_name = load_named(folder, names, models_dirs or [])
    models = [by_name[n] for n in names]
    check_output_folder(out, [f for m in models for f in m.files], replace=overwrite)
    with stage as tmp:
        mark_output(tmp, "sample-dataset")
        return _make(tmp, layout, names, models, scenes, frames_per_scene, seed, width,
                     height, renderer, distance)


def _make(out: Path, layout: Layout, names: list[str], models: list[ObjectModel],
          scenes: int, frames_per_scene: int, seed: int, width: int, height: int,
          renderer: str, distance: tuple[float, float]) -> SampleTruth:
    cam = preset_camera("ycbv", width, height)
    r = Renderer(backend=renderer)  # type: ignore[arg-type]
    truth = SampleTruth()
    offsets = {m.name: np.asarray(m.mesh.bounds[0]) for m in models}
    truth.bop_offset = offsets
    occ = _occluder_model()
    _write_models(out, layout, models, offsets)
    keys = []
    tick, close = progress(scenes * frames_per_scene, 0, "sample-dataset", "frames")
    for s in range(scenes):
        scene_cam: dict[str, dict] = {}
        scene_gt: dict[str, list] = {}
        scene_info: dict[str, list] = {}
        for f in range(frames_per_scene):
            streams = Streams(seed, s * frames_per_scene + f)  # each frame is an item
            poses = _poses(streams.rng("poses"), cam, len(models), distance)
            T_occ = _occluder_pose(streams.rng("occluder"), poses[0])
            o, _ = r.render_instances(cam, [*models, occ], [*poses, T_occ],
                                      Light(direction=(0.2, -0.4, 1.0)))
            occ_mask = o.instance == len(models) + 1
            if layout == "ycbv":
                key = f"{s:04d}/{f + 1:06d}"
                _write_ycbv_frame(out, key, o, models, poses, cam)
            else:
                key = f"{s:06d}/{f:06d}"
                am = label_view(AmodalCompleter(), ViewObjects(models, poses, cam.K, cam.width,
                                                               cam.height),
                                o, rasterized=True).amodal
                scene_cam[str(f)] = {"cam_K": cam.K.reshape(-1).tolist(),
                                     "depth_scale": BOP_DEPTH_SCALE}
                scene_gt[str(f)], scene_info[str(f)] = _write_bop_frame(
                    out, s, f, o, am, models, poses, offsets)
            keys.append(key)
            tick()
            truth.occluder[key] = occ_mask
            truth.T_cam_obj[key] = poses
            truth.objects[key] = names
        if layout == "bop":
            sd = out / "test" / f"{s:06d}"
            for fname, data in (("scene_camera", scene_cam), ("scene_gt", scene_gt),
                                ("scene_gt_info", scene_info)):
                bop.save_scene_file(sd, fname, data)
    if layout == "ycbv":
        atomic_write_text(out / "classes.txt", "".join(f"{n}\n" for n in names))
        half = max(1, len(keys) // 2)
        atomic_write_text(out / "image_sets" / "train.txt",
                          "".join(f"{k}\n" for k in keys[:half]))
        atomic_write_text(out / "image_sets" / "val.txt",
                          "".join(f"{k}\n" for k in keys[half:]))
    close()
    r.close()
    return truth


def _write_models(out: Path, layout: Layout, models: list[ObjectModel],
                  offsets: dict[str, np.ndarray]) -> None:
    import trimesh

    info = {}
    for m in models:
        if layout == "ycbv":
            mesh = trimesh.Trimesh(m.mesh.vertices, m.mesh.faces, process=False)
            data = mesh.export(file_type="obj")
            atomic_write_text(out / "models" / m.name / "textured_simple.obj", str(data))
        else:
            v = (np.asarray(m.mesh.vertices) - offsets[m.name]) * 1000.0
            mesh = trimesh.Trimesh(v, m.mesh.faces, process=False)
            ply = mesh.export(file_type="ply")
            assert isinstance(ply, bytes)
            atomic_write_bytes(out / "models" / f"obj_{m.id:06d}.ply", ply)
            lo, hi = mesh.bounds
            info[str(m.id)] = {"diameter": float(np.linalg.norm(hi - lo)),
                               "min_x": lo[0], "min_y": lo[1], "min_z": lo[2],
                               "size_x": hi[0] - lo[0], "size_y": hi[1] - lo[1],
                               "size_z": hi[2] - lo[2]}
    if layout == "bop":
        bop.save_models_info(out, {k: {kk: float(vv) for kk, vv in v.items()}
                                   for k, v in info.items()})


def _write_ycbv_frame(out: Path, key: str, o, models: list[ObjectModel],  # noqa: ANN001
                      poses: list[np.ndarray], cam: Camera) -> None:
    from scipy.io import savemat

    base = out / "data" / key
    label = np.where(o.instance <= len(models), o.instance, 0).astype(np.uint8)
    write_png(Path(f"{base}-color.png"), o.rgb[..., ::-1])
    write_png(Path(f"{base}-label.png"), label)
    depth = np.clip(np.round(o.depth * YCBV_FACTOR_DEPTH), 0, 65535).astype(np.uint16)
    write_png(Path(f"{base}-depth.png"), depth)
    P = np.stack([T[:3, :4] for T in poses], axis=2)
    centers = np.array([(cam.K @ T[:3, 3])[:2] / T[2, 3] for T in poses])
    meta = {"poses": P, "cls_indexes": np.arange(1, len(models) + 1, dtype=np.float64)[:, None],
            "intrinsic_matrix": cam.K, "factor_depth": np.array([[YCBV_FACTOR_DEPTH]]),
            "center": centers, "rotation_translation_matrix": np.eye(4)[:3]}
    buf = io.BytesIO()
    savemat(buf, meta)
    atomic_write_bytes(Path(f"{base}-meta.mat"), buf.getvalue())


def _write_bop_frame(out: Path, s: int, f: int, o, am, models: list[ObjectModel],  # noqa: ANN001
                     poses: list[np.ndarray], offsets: dict[str, np.ndarray]):  # noqa: ANN202
    sd = out / "test" / f"{s:06d}"
    write_png(sd / "rgb" / f"{f:06d}.png", o.rgb[..., ::-1])
    write_png(sd / "depth" / f"{f:06d}.png", depth_png(o.depth, BOP_DEPTH_SCALE))
    gts, infos = [], []
    for k, (m, T) in enumerate(zip(models, poses, strict=True)):
        T_bop = T @ make_T(np.eye(3), offsets[m.name])  # the model frame moved to its corner
        gts.append({"cam_R_m2c": T_bop[:3, :3].reshape(-1).tolist(),
                    "cam_t_m2c": (T_bop[:3, 3] * 1000.0).tolist(), "obj_id": m.id})
        visib = o.instance == k + 1
        write_png(sd / "mask" / f"{f:06d}_{k:06d}.png", am[k].mask.full().astype(np.uint8) * 255)
        write_png(sd / "mask_visib" / f"{f:06d}_{k:06d}.png", visib.astype(np.uint8) * 255)
        n_all = am[k].px
        shown = bool(visib.any())
        infos.append({"bbox_obj": bop_box(am[k].box_all or am[k].mask.tight().box)
                      if shown else bop_box(None),
                      "bbox_visib": bop_box(tight_box(visib)),
                      "px_count_all": n_all,
                      "px_count_valid": int((am[k].mask.full() & (o.depth > 0)).sum()),
                      "px_count_visib": int(visib.sum()),
                      "visib_fract": float(visib.sum() / n_all) if n_all else 0.0})
    return gts, infos
