"""render's world for one worker (`Context`, made by `setup`): the models, the physics, the
photos and textures, the output formats and, with `--renderer cycles`, the worker's Blender
session; and `shade_scene`, the shading scene of one style of a drop. `datagen render` and
`sample-dataset --layout capture` build their scenes from it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from datagen.io.formats import Format, get_formats
from datagen.io.images import BackgroundWriter
from datagen.labels.amodal import AmodalCompleter
from datagen.labels.raycast import ray_threads
from datagen.labels.records import MaskFormat
from datagen.paths import meshes_dir, specs_dir
from datagen.render import cycles
from datagen.render.shading import ShadeScene
from datagen.scene import textures
from datagen.scene.config import CLUTTER, RenderConfig
from datagen.scene.environments import Room, environment_boxes
from datagen.scene.looks import (
    add_environment,
    add_object,
    clutter_material,
    dr_materials,
    env_materials,
    pr_materials,
    random_material,
    read_textures,
)
from datagen.scene.physics import Physics, Support
from datagen.specs.load import ObjectModel, load_named, simple_model

DISTRACTORS = ("box", "cylinder", "sphere", "cone", "capsule", "torus")
DISTRACTOR_ID = 900  # distractors are not annotated; ids only name their bodies
CLUTTER_ID = 950  # nor is clutter


def load_models(cfg: RenderConfig) -> dict[str, ObjectModel]:
    return load_named(Path(cfg.specs) if cfg.specs else specs_dir(), cfg.objects,
                      [Path(m) for m in cfg.models])


def warn_untextured(models: dict[str, ObjectModel]) -> None:
    """The one-line warning of each object drawn in a flat colour for want of a texture
    (once per run, in the main process)."""
    from datagen.specs.load import warn_untextured as warn

    warn(list(models.values()))


def distractor_models() -> list[ObjectModel]:
    return [simple_model(f"distractor_{n}", DISTRACTOR_ID + k,
                         meshes_dir() / "distractors" / f"{n}.obj")
            for k, n in enumerate(DISTRACTORS)]


def clutter_models() -> list[ObjectModel]:
    return [simple_model(f"clutter_{n}", CLUTTER_ID + k, meshes_dir() / "clutter" / f"{n}.obj")
            for k, n in enumerate(CLUTTER)]


@dataclass
class Context:
    cfg: RenderConfig
    out: Path
    physics: Physics
    models: dict[str, ObjectModel]
    distractors: list[ObjectModel]
    clutter: list[ObjectModel]
    photos: list[Path]
    surfaces: list[np.ndarray]  # the user's photo textures (RGB)
    formats: list[Format]
    mask_format: MaskFormat
    completer: AmodalCompleter = field(default_factory=AmodalCompleter)
    writer: BackgroundWriter = field(default_factory=BackgroundWriter)
    cycles: cycles.CyclesRenderer | None = None  # the worker's Blender session

    def close(self) -> None:
        self.writer.close()
        self.physics.close()
        if self.cycles is not None:
            self.cycles.close()


def cycles_settings(cfg: RenderConfig) -> cycles.CyclesSettings:
    c = cfg.cycles
    return cycles.CyclesSettings(c.samples, c.denoiser, c.bounces, c.adaptive_threshold,
                                 c.hdri, c.hdri_strength, ray_threads())


def setup(config: dict, out: Path) -> Context:
    cfg = RenderConfig.model_validate(config["render"])
    photos = textures.photos_in(Path(cfg.backgrounds)) if cfg.backgrounds else []
    return Context(cfg, Path(out), Physics(Support(cfg.support, cfg.support_size), cfg.max_steps),
                   load_models(cfg), distractor_models(), clutter_models(), photos,
                   read_textures(Path(cfg.textures) if cfg.textures else None),
                   get_formats(cfg.formats), config["mask_format"],
                   cycles=cycles.CyclesRenderer(cycles_settings(cfg))
                   if cfg.renderer == "cycles" else None)


def shade_scene(ctx: Context, rng: np.random.Generator, pr: bool, models: list[ObjectModel],
                dist: list[ObjectModel], poses: list[np.ndarray],
                room: Room | None = None,
                clutter: Sequence[tuple[ObjectModel, np.ndarray]] = ()
                ) -> tuple[ShadeScene, dict]:
    """The shading scene of one style of the current drop: objects, distractors, clutter
    and the environment with materials drawn from `rng` (a scene's stream ("look", pr));
    also what the surfaces are."""
    boxes = environment_boxes(ctx.physics.support, pr, room)
    # Cycles: the same scene, also keeping its surfaces for Blender
    shade = (cycles.CyclesScene if ctx.cycles is not None else ShadeScene)(ray_threads())
    for i, (m, T) in enumerate(zip(models, poses, strict=False)):
        add_object(shade, m, T, pr_materials(m) if pr else dr_materials(m, rng), i + 1)
    for m, T in zip(dist, poses[len(models):], strict=True):
        # a pair's PR twin: household materials, as the clutter's (the DR twin: random)
        mat = clutter_material(rng) if pr else random_material(rng, "distractor")
        add_object(shade, m, T, [mat] * len(m.parts))
    for m, T in clutter:
        mat = clutter_material(rng) if pr else random_material(rng, "clutter")
        add_object(shade, m, T, [mat] * len(m.parts))
    env, chosen = env_materials(boxes, pr, ctx.cfg.support, rng, ctx.surfaces)
    add_environment(shade, boxes, env)
    return shade, chosen
