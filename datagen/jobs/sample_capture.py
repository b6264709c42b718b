"""`datagen sample-dataset OUT --layout capture`: a synthetic RGB-D capture with known
ground truth, to try (and test) `datagen label-icp` without a sensor.

Objects are dropped with physics on the textured table of the PR room (as `render` does),
then a camera orbits them: yaw sweeping `sweep_deg` around the objects, pitch and distance
varying smoothly, looking at their centre. Depth comes through the Kinect-like sensor model
by default (axial noise, no return at depth edges and grazing angles, dropouts). The capture
layout is docs/formats.md#rgb-d-captures; `truth.json` holds what a labeler should find:
T_world_obj per object and the trajectory (world = the first camera, as label-icp's).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from datagen.capture.reader import tum_lines, write_camera_json
from datagen.errors import InputError
from datagen.geometry.se3 import inv_T, look_at
from datagen.io.images import depth_png, write_png
from datagen.outdir import check_output_folder, mark_output, staged_folder
from datagen.paths import atomic_write_text, link_file, meshes_dir, specs_dir
from datagen.run.runner import progress
from datagen.run.seeds import Streams
from datagen.scene import depth_noise
from datagen.scene.lights import pr_lighting

DEPTH_SCALE_M = 0.0001  # metres per depth unit (0.1 mm), as datagen's BOP depth


def make_capture(out: Path, objects: list[str], frames: int = 60, seed: int = 0,
                 width: int = 640, height: int = 480, models_dirs: list[Path] | None = None,
                 specs: Path | None = None, noise: str = "kinect", trajectory: bool = True,
                 sweep_deg: float = 300.0, copy_models: bool = True,
                 overwrite: bool = False,
                 placed: dict[str, np.ndarray] | None = None) -> dict:
    """Write the capture into `out` (new or empty; with `overwrite`, what it holds is
    replaced once the new one is complete); return the truth (also truth.json).
    `placed`: T_world_obj per object (the table top is z = 0, metres) instead of a drop
    with physics, to stage a scene (a bowl upright, a marker lying across a box)."""
    out = Path(out)
    # what the models are read from (specs, the folders their meshes are found in)
    check_output_folder(out, (specs or specs_dir(), meshes_dir(), *(models_dirs or [])),
                        replace=overwrite)
    stage = staged_folder(out, replace=overwrite)  # a non-empty --out is refused here
    if not 1 <= frames <= 10_000 or seed < 0:
        raise InputError("a sample capture has 1 to 10,000 frames and a seed >= 0")
    if noise not in depth_noise.MODELS:
        raise InputError(f"depth noise {noise!r}: one of {', '.join(depth_noise.MODELS)}")
    with stage as tmp:
        mark_output(tmp, "sample-capture")
        return _make(tmp, objects, frames, seed, width, height, models_dirs or [], specs,
                     noise, trajectory, sweep_deg, copy_models, placed)


def _make(out: Path, objects: list[str], frames: int, seed: int, width: int, height: int,
          models_dirs: list[Path], specs: Path | None, noise: str, trajectory: bool,
          sweep_deg: float, copy_models: bool,
          placed: dict[str, np.ndarray] | None) -> dict:
    from datagen.scene.config import RenderConfig
    from datagen.scene.world import setup, shade_scene

    cfg = RenderConfig(preset="pr", objects=objects, objects_per_scene=(len(objects),
                                                                         len(objects)),
                       width=width, height=height, camera_model="realsense",
                       specs=str(specs or ""), models=[str(m) for m in models_dirs])
    ctx = setup({"render": cfg.model_dump(mode="json"), "mask_format": "rle"}, out)
    try:
        streams = Streams(seed, 0)  # the capture is one item: one stream per purpose
        models = [ctx.models[n] for n in objects]
        if placed is None:
            drop = ctx.physics.drop(models, streams.rng("physics"), settle=len(models))
            object_poses = drop.poses
        else:
            missing = [n for n in objects if n not in placed]
            if missing:
                raise InputError(f"placed: no pose for {', '.join(missing)}")
            object_poses = [np.asarray(placed[n], float) for n in objects]
        shade, _ = shade_scene(ctx, streams.rng("look"), True, models, [], object_poses)
        cam = cfg.camera_intrinsics()
        target = np.mean([T[:3, 3] for T in object_poses], axis=0)
        lighting = pr_lighting(streams.rng("light"), target)
        yaw0 = streams.rng("camera").uniform(0, 2 * np.pi)
        T_world_cams = []
        tick, close = progress(frames, 0, "sample capture", "frames")
        for i in range(frames):
            a = i / max(frames - 1, 1)
            yaw = yaw0 + np.radians(sweep_deg) * a
            pitch = np.radians(50 + 12 * np.sin(2 * np.pi * a))
            dist = 0.62 + 0.06 * np.cos(2 * np.pi * a)
            eye = target + dist * np.array([np.cos(pitch) * np.cos(yaw),
                                            np.cos(pitch) * np.sin(yaw), np.sin(pitch)])
            T_wc = look_at(eye, target)
            T_world_cams.append(T_wc)
            shaded = shade.render(cam, inv_T(T_wc), lighting, streams.rng("shade", i),
                                  cfg.supersample)
            d = depth_noise.apply(shaded.depth, cam.K, noise, streams.rng("noise", i),
                                  depth_noise.Surface(shaded.albedo, shaded.specular),
                                  streams.rng("noise-pattern"))  # shared by the frames
            write_png(out / "rgb" / f"{i:06d}.png", shaded.rgb[..., ::-1])
            write_png(out / "depth" / f"{i:06d}.png", depth_png(d, DEPTH_SCALE_M * 1000))
            tick()
        close()
    finally:
        ctx.close()
    write_camera_json(out, cam.K, width, height, DEPTH_SCALE_M)
    # ground truth in the frame label-icp uses when it estimates the trajectory: the first
    # camera's
    T0 = inv_T(T_world_cams[0])
    traj = [T0 @ T for T in T_world_cams]
    if trajectory:
        atomic_write_text(out / "trajectory.txt", tum_lines(traj))
    if copy_models:  # a YCB-Video-style models folder (<class>/<mesh>), as captures ship
        for m in models:
            if m.mesh_path.parent.name == m.name:
                link_file(out / "models" / m.name / m.mesh_path.name, m.mesh_path)
    poses = {m.name: (T0 @ T).tolist() for m, T in zip(models, object_poses, strict=True)}
    truth = {"objects": poses,
             "trajectory": [T.tolist() for T in traj], "seed": seed, "noise": noise,
             "frames": frames}
    atomic_write_text(out / "truth.json", json.dumps(truth))
    import yaml

    # guesses 3 cm and 20 degrees off, to try `label-icp --init` with
    atomic_write_text(out / "init_guess.yaml",
                      yaml.safe_dump(perturbed_init(poses, seed)))
    return truth


def perturbed_init(objects: dict, seed: int = 1, shift: float = 0.03,
                   turn_deg: float = 20.0) -> dict:
    """init.yaml content from true poses: each T_world_obj turned `turn_deg` about a random
    axis through the object origin and moved `shift` metres in a random direction (the
    guesses label-icp's tests and benchmark start from)."""
    from scipy.spatial.transform import Rotation

    rng = Streams(seed, 0).rng("init-guess")
    out = {}
    for name, T in objects.items():
        axis, d = rng.normal(size=3), rng.normal(size=3)
        P = np.eye(4)
        P[:3, :3] = Rotation.from_rotvec(axis / np.linalg.norm(axis) *
                                         np.radians(turn_deg)).as_matrix()
        T2 = np.asarray(T) @ P
        T2[:3, 3] += d / np.linalg.norm(d) * shift
        out[name] = {"T_world_obj": T2.tolist()}
    return out
