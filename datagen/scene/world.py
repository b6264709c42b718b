"""render's world for one worker (`Context`, made by `setup`): the models, the physics, the
photos and textures, the output formats and, with `--renderer cycles` or `pybullet`, the
worker's colour drawer (a Blender session, a pybullet process); and `shade_scene`, the
shading scene of one style of a drop. `datagen render` and `sample-dataset --layout
capture` build their scenes from it."""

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
from datagen.render.pybullet_drawer import PybulletDrawer, PybulletSettings
from datagen.render.recorded import Drawer, RecordedScene
from datagen.render.shading import ShadeScene
from datagen.scene import textures
from datagen.scene.config import CLUTTER, RenderConfig
from datagen.scene.environments import Room, environment_boxes
from datagen.scene.looks import (
    add_environment,
    add_object,
    clutter_material,
    clutter_materials,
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


#: the monitor's parts (meshes/make_meshes.py): the screen's glass, a 3 mm slab in front of
#: the panel (its faces' centroids lie within 1.6 mm of the slab's middle plane, the
#: panel's front 1.7 mm away), and the rest (bezel, back, neck, foot): a material each
MONITOR_PARTS = (
    "  - {name: screen, id: 1, affordance: support, select: {coords: centered, obox: "
    "{center: [0.0, -0.0567, 0.05], half: [0.237, 0.0016, 0.137]}}}\n"
    "  - {name: body, id: 2, affordance: support, select: rest}\n")
CLUTTER_PARTS = {"monitor": MONITOR_PARTS}


def clutter_models() -> list[ObjectModel]:
    return [simple_model(f"clutter_{n}", CLUTTER_ID + k, meshes_dir() / "clutter" / f"{n}.obj",
                         parts=CLUTTER_PARTS.get(n))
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
    drawer: Drawer | None = None  # the colour drawer of a renderer other than raycast

    def close(self) -> None:
        self.writer.close()
        self.physics.close()
        if self.drawer is not None:
            self.drawer.close()


def cycles_settings(cfg: RenderConfig) -> cycles.CyclesSettings:
    c = cfg.cycles
    return cycles.CyclesSettings(c.samples, c.denoiser, c.bounces, c.adaptive_threshold,
                                 c.hdri, c.hdri_strength, ray_threads())


def make_drawer(cfg: RenderConfig) -> Drawer | None:
    """The worker's colour drawer of `cfg.renderer` (None: the ray caster's own colour)."""
    if cfg.renderer == "cycles":
        return cycles.CyclesRenderer(cycles_settings(cfg))
    if cfg.renderer == "pybullet":
        return PybulletDrawer(PybulletSettings(cfg.pybullet.backend, cfg.pybullet.supersample))
    return None


def setup(config: dict, out: Path) -> Context:
    cfg = RenderConfig.model_validate(config["render"])
    photos = textures.photos_in(Path(cfg.backgrounds)) if cfg.backgrounds else []
    return Context(cfg, Path(out), Physics(Support(cfg.support, cfg.support_size), cfg.max_steps),
                   load_models(cfg), distractor_models(), clutter_models(), photos,
                   read_textures(Path(cfg.textures) if cfg.textures else None),
                   get_formats(cfg.formats), config["mask_format"], drawer=make_drawer(cfg))


def shade_scene(ctx: Context, rng: np.random.Generator, pr: bool, models: list[ObjectModel],
                dist: list[ObjectModel], poses: list[np.ndarray],
                room: Room | None = None,
                clutter: Sequence[tuple[ObjectModel, np.ndarray]] = ()
                ) -> tuple[ShadeScene, dict]:
    """The shading scene of one style of the current drop: objects, distractors, clutter
    and the environment with materials drawn from `rng` (a scene's stream ("look", pr));
    also what the surfaces are."""
    boxes = environment_boxes(ctx.physics.support, pr, room)
    # another drawer: the same scene, also keeping its surfaces for that drawer
    shade = (RecordedScene if ctx.drawer is not None else ShadeScene)(ray_threads())
    for i, (m, T) in enumerate(zip(models, poses, strict=False)):
        add_object(shade, m, T, pr_materials(m) if pr else dr_materials(m, rng), i + 1)
    for m, T in zip(dist, poses[len(models):], strict=True):
        # a pair's PR twin: household materials, as the clutter's (the DR twin: random)
        mat = clutter_material(rng, None, ctx.surfaces) if pr else \
            random_material(rng, "distractor")
        add_object(shade, m, T, [mat] * len(m.parts))
    for m, T in clutter:
        mats = clutter_materials(rng, m, ctx.surfaces) if pr else \
            [random_material(rng, "clutter")] * len(m.parts)
        add_object(shade, m, T, mats)
    env, chosen = env_materials(boxes, pr, ctx.cfg.support, rng, ctx.surfaces)
    add_environment(shade, boxes, env)
    return shade, chosen
