"""`datagen demo`: a small labelled dataset of the shipped objects at random poses.

No physics: objects float in front of the camera at random orientations, so they overlap and
occlude each other. It exercises the whole chain (specs -> renderer -> labels -> COCO/BOP
writers -> validate) on shipped data alone. `renderer: cycles` path-traces the colour image
with Blender's Cycles (datagen.render.cycles: the objects in their PR materials, a key light
from the stream "light" on the camera's side, the ambient level as the world colour); the
labels and depth stay pybullet's (EGL or TinyRenderer, as "auto").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, cast

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictInt, model_validator

from datagen.errors import InputError
from datagen.geometry.camera import Camera, preset_camera
from datagen.geometry.se3 import make_T, random_rotation
from datagen.io import bop
from datagen.io.dataset import BopDataset, catalog_of, finish, specs_info
from datagen.io.formats import Format, get_formats
from datagen.io.frame import Frame, write_frame
from datagen.io.images import BackgroundWriter
from datagen.labels.amodal import AmodalCompleter
from datagen.labels.raycast import ray_threads
from datagen.labels.records import FrameRecord, MaskFormat
from datagen.labels.view import ViewObjects, label_view
from datagen.limits import MAX_INSTANCES, MAX_ITEMS, check_image_size, check_intrinsics
from datagen.paths import specs_dir
from datagen.render import cycles
from datagen.render.lighting import Light
from datagen.render.pybullet_backend import Backend as RasterBackend
from datagen.render.pybullet_backend import Renderer
from datagen.render.shading import AreaLight, Lighting
from datagen.run.runner import Backend, Job, LocalBackend, run_job
from datagen.run.seeds import Streams
from datagen.specs.load import ObjectModel, load_named, warn_untextured

DEFAULT_OBJECTS = ["mallet", "spatula", "wooden_spoon", "screwdriver", "garden_shovel"]
SPLIT = "train"
DEPTH_SCALE = 0.1  # BOP depth_scale: depth in mm = png value x 0.1


class DemoConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=False)

    images: int = Field(12, ge=1, le=MAX_ITEMS)
    objects: list[str] = Field(default_factory=lambda: list(DEFAULT_OBJECTS), min_length=1)
    min_objects: int = Field(3, ge=1)
    max_objects: int = Field(5, ge=1, le=MAX_INSTANCES)
    width: StrictInt = Field(640, ge=8)
    height: StrictInt = Field(480, ge=8)
    #: fx, fy, cx, cy in pixels; None: the camera preset scaled to width x height
    intrinsics: tuple[float, float, float, float] | None = None
    camera_model: Literal["realsense", "xtion", "zed", "ycbv"] = "realsense"
    distance: tuple[float, float] = (0.45, 0.9)  # metres
    images_per_scene: int = Field(1000, ge=1)
    specs: str = ""  # folder of part specs; empty = shipped part_specs/
    models: list[str] = Field(default_factory=list)  # extra mesh folders (e.g. baked models)
    #: pybullet's rasterizer (auto, egl, tiny) for everything, or cycles for the colour image
    renderer: Literal["auto", "egl", "tiny", "cycles"] = "auto"
    samples: int = Field(32, ge=1, le=4096)  # cycles: paths per pixel (OpenImageDenoise on)
    formats: list[Literal["coco", "bop"]] = Field(
        default_factory=lambda: ["coco", "bop"])  # type: ignore[arg-type]
    contiguous_ids: bool = False  # objects.json category ids 1..C (object_id: the spec id)

    @model_validator(mode="after")
    def _limits(self) -> DemoConfig:
        if self.min_objects > self.max_objects:
            raise ValueError(f"min_objects {self.min_objects} > max_objects {self.max_objects}")
        if not 0 < self.distance[0] <= self.distance[1] <= 9:
            raise ValueError("distance must satisfy 0 < min <= max <= 9 (metres)")
        try:
            check_image_size(self.width, self.height, what="resolution")
            if self.intrinsics is not None:
                check_intrinsics(*self.intrinsics, self.width, self.height)
        except InputError as e:
            raise ValueError(e.problem) from None
        return self

    def camera(self) -> Camera:
        if self.intrinsics is None:
            return preset_camera(self.camera_model, self.width, self.height)
        return Camera.from_fxfy(*self.intrinsics, self.width, self.height)


@dataclass
class Context:
    cfg: DemoConfig
    out: Path
    renderer: Renderer
    models: dict[str, ObjectModel]
    formats: list[Format]
    mask_format: MaskFormat
    writer: BackgroundWriter = field(default_factory=BackgroundWriter)
    completer: AmodalCompleter = field(default_factory=AmodalCompleter)
    cycles: cycles.CyclesRenderer | None = None

    def close(self) -> None:
        self.writer.close()
        self.renderer.close()
        if self.cycles is not None:
            self.cycles.close()


def load_models(cfg: DemoConfig) -> dict[str, ObjectModel]:
    return load_named(Path(cfg.specs) if cfg.specs else specs_dir(), cfg.objects,
                      [Path(m) for m in cfg.models])


def setup(config: dict, out: Path) -> Context:
    cfg = DemoConfig.model_validate(config["demo"])
    traced = cfg.renderer == "cycles"
    backend = cast(RasterBackend, "auto" if traced else cfg.renderer)  # cycles: labels by auto
    return Context(cfg, Path(out), Renderer(backend=backend),
                   load_models(cfg), get_formats(cfg.formats), config["mask_format"],
                   cycles=cycles.CyclesRenderer(cycles.CyclesSettings(
                       samples=cfg.samples, threads=ray_threads())) if traced else None)


def traced_rgb(ctx: Context, models: list[ObjectModel], T_cam_objs: list[np.ndarray],
               light: Light, streams: Streams, tags: np.ndarray) -> tuple[np.ndarray, float]:
    """Cycles' colour image of the demo frame (camera = world) and how well its
    object-index pass agrees with the labels away from edges."""
    from datagen.scene.looks import add_object, pr_materials

    assert ctx.cycles is not None
    cam = ctx.cfg.camera()
    scene = cycles.CyclesScene(ray_threads())
    for i, (m, T) in enumerate(zip(models, T_cam_objs, strict=True)):
        add_object(scene, m, T, pr_materials(m), i + 1)
    centre = np.mean([T[:3, 3] for T in T_cam_objs], axis=0)
    d = np.asarray(light.direction, float)
    # the light 1.2 m from the objects on the camera's side (camera frame: z forward, y down)
    side = np.array([d[0], -abs(d[1]) - 0.3, -abs(d[2]) - 0.5])
    p = centre + 1.2 * side / np.linalg.norm(side)
    amb = float(light.ambient) * 0.35
    lighting = Lighting((AreaLight((float(p[0]), float(p[1]), float(p[2])), 0.15,
                                   intensity=float(light.diffuse) + 0.6, reference_m=1.2),),
                        (amb, amb, amb))
    seed = int(streams.seed_sequence("cycles", 0).generate_state(1)[0])
    img = ctx.cycles.render(scene, cam, np.eye(4), lighting, seed)
    return img.rgb, cycles.index_agreement(img.object_index, tags)


def sample_poses(cfg: DemoConfig, cam: Camera, n: int, rng: np.random.Generator) -> list:
    poses = []
    for _ in range(n):
        z = rng.uniform(*cfg.distance)
        u = rng.uniform(0.2, 0.8) * cam.width
        v = rng.uniform(0.2, 0.8) * cam.height
        t = np.array([(u - cam.K[0, 2]) / cam.K[0, 0] * z, (v - cam.K[1, 2]) / cam.K[1, 1] * z, z])
        poses.append(make_T(random_rotation(rng), t))
    return poses


def work(ctx: Context, index: int, streams: Streams) -> FrameRecord:
    cfg = ctx.cfg
    cam = cfg.camera()
    rng = streams.rng("layout")
    n = int(rng.integers(cfg.min_objects, cfg.max_objects + 1))
    names = [cfg.objects[int(k)] for k in rng.integers(0, len(cfg.objects), size=n)]
    models = [ctx.models[nm] for nm in names]
    poses = sample_poses(cfg, cam, n, rng)
    lrng = streams.rng("light")
    d = lrng.normal(size=3)
    light = Light(direction=tuple(d / np.linalg.norm(d) + [0, 0, 1.0]),
                  ambient=float(lrng.uniform(0.4, 0.7)), diffuse=float(lrng.uniform(0.3, 0.6)))
    out, alone = ctx.renderer.render_instances(cam, models, poses, light, amodal=True)
    labels = label_view(ctx.completer, ViewObjects(models, poses, cam.K, cam.width, cam.height),
                        out, rasterized=True, alone=alone).instances()
    rgb, agreement = out.rgb, None
    if ctx.cycles is not None:  # only the colour image changes
        rgb, agreement = traced_rgb(ctx, models, poses, light, streams, out.instance)
    scene_id, im_id = divmod(index, cfg.images_per_scene)
    frame = Frame(index, scene_id, im_id, cam, labels, bop.frame_paths(SPLIT, scene_id, im_id),
                  SPLIT, rgb, out.depth, DEPTH_SCALE)
    rec = write_frame(ctx.out, frame, ctx.formats, ctx.mask_format, ctx.writer)
    if agreement is not None:  # Cycles' object-index pass against the masks
        cast(dict, rec)["cycles_index_agreement"] = agreement
    ctx.writer.wait()
    return rec


def run_demo(cfg: DemoConfig, out: Path, seed: int, workers: int = 1, resume: bool = False,
        overwrite: bool = False,
             mask_format: MaskFormat = "rle", command: str = "datagen demo",
             backend: Backend | None = None) -> dict:
    models = load_models(cfg)  # validate objects before anything is written
    warn_untextured(list(models.values()))
    get_formats(cfg.formats)
    if cfg.renderer == "cycles":
        cycles.require_bpy()
    ms = list(models.values())
    job = Job(name="demo", out=Path(out), seed=seed, n_items=cfg.images,
              config={"demo": cfg.model_dump(mode="json"), "seed": seed,
                      "mask_format": mask_format,
                      "inputs": {"models": {m.name: m.digest for m in ms}}},
              setup=setup, work=work, unit="images",
              inputs=(Path(cfg.specs) if cfg.specs else specs_dir(),
                      *(f for m in ms for f in m.files)))
    with run_job(job, backend or LocalBackend(workers), resume, overwrite) as (records, stats):
        cam = cfg.camera()
        manifest = finish(Path(out), records, catalog_of(ms), specs_info(ms), command, seed,
                          cfg.model_dump(mode="json"), SPLIT, cfg.formats,
                          bop_dataset=BopDataset(ms, cam.K, cam.width, cam.height, DEPTH_SCALE),
                          contiguous_ids=cfg.contiguous_ids,
                          extra={"renderer": {"name": "cycles", "samples": cfg.samples,
                                              "denoiser": "openimagedenoise",
                                              "bpy_version": cycles.bpy_version()}
                                 if cfg.renderer == "cycles" else {"name": cfg.renderer}})
    manifest["run"] = stats
    return manifest
