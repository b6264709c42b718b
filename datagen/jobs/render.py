"""`datagen render`: synthetic scenes of objects dropped with physics, PR and DR styles.

One run-layer item is one scene: objects (and, for DR, distractor shapes) are set on a table
or in a bin as `placement` says (datagen.scene.placement: dropped, or standing on their
base, some lying or leaning) and settled by physics; then `views` cameras look at them from
sampled yaw, pitch and distance. Scene i draws from its own streams (`Streams(seed, i)`):
"layout" (which objects), "physics" (a drop) or "placement", "environment" (DR support and
distractor colours), "light"
(the PR light), and per view v ("camera", v), ("light", v), ("background", v), ("noise", v).
So the dataset is the same for any number of workers, after kill + --resume, and an
optional stage (depth noise, more DR lights, photo backgrounds) changes no other draw.

Labels, depth and the colour image come from rays through the pixel centres
(datagen.render.shading; pybullet only simulates the drop): the colour image is shaded
there (soft shadows of area lights, ambient occlusion, materials — a mesh's texture image,
the spec's colours, never label colours — `supersample` x `supersample` samples per pixel
on edges), unless `renderer` names another drawer of the same recorded scene (Cycles,
pybullet: datagen.render.recorded), which then draws the colour image alone.
PR ("photorealistic-style", Falling Things): a room made per scene from seamless
metric materials (or `textures` photos), 1-3 area lights per scene. DR (domain-randomized,
Tobin et al. 2017, Tremblay et al. 2018): random materials on objects, distractors and
support made for each scene, a background of a solid colour, a multi-colour grid or a
photo, `dr_lights` random lights per view, resting and flying distractors, optional sensor
effects. Pair (`--preset pair`): each scene and camera twice, first PR (views 0..V-1) then
DR (views V..2V-1) of the same drop and distractors; the DR twin reuses the PR view's
labels, so masks, parts, poses and amodal masks are identical and only the pixels differ.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np

from datagen.errors import InputError
from datagen.geometry.camera import Camera
from datagen.geometry.se3 import inv_T, make_T, random_rotation, rot_z
from datagen.io import bop
from datagen.io.dataset import BopDataset, catalog_of, finish, specs_info
from datagen.io.formats import get_formats
from datagen.io.frame import Frame, write_frame
from datagen.io.images import depth_png
from datagen.labels.instances import InstanceLabel
from datagen.labels.records import FrameRecord, MaskFormat, SceneRecord, pose_list
from datagen.labels.view import ViewObjects, label_view
from datagen.paths import files_digest, specs_dir
from datagen.render import cycles, pybullet_drawer
from datagen.render.output import RenderOutput
from datagen.render.recorded import Drawer, RecordedScene, index_agreement
from datagen.render.shading import Lighting, ShadeScene
from datagen.run.runner import Backend, Job, LocalBackend, run_job
from datagen.run.seeds import Streams
from datagen.scene import depth_noise, rgb_sensor, textures
from datagen.scene.cameras import sample_camera
from datagen.scene.config import RenderConfig
from datagen.scene.environments import Room, draw_room
from datagen.scene.lights import dr_lighting, pr_lighting
from datagen.scene.physics import Support
from datagen.scene.placement import place
from datagen.scene.sensor import sensor_effects
from datagen.scene.world import (
    Context,
    clutter_models,
    distractor_models,
    load_models,
    setup,
    shade_scene,
    warn_untextured,
)
from datagen.specs.load import ObjectModel

log = logging.getLogger(__name__)
DEPTH_SCALE = 0.1


@dataclass
class _View:
    """What the two images of a pair share: the camera and the labels."""

    T_world_cam: np.ndarray
    info: dict
    labels: list[InstanceLabel] | None = None


def _variant(ctx: Context, index: int, streams: Streams, style: str, models: list[ObjectModel],
             look: tuple[ShadeScene, dict], poses: list[np.ndarray], views: list[_View],
             im0: int) -> list[FrameRecord]:
    """Render every view of one style (pr or dr) of the current drop, shaded from `look`,
    as images im0, im0+1.. of scene `index`; views whose labels are already known (the PR
    twin of a pair) keep them."""
    cfg = ctx.cfg
    pr = style == "pr"
    n = len(models)
    shade, surfaces = look
    cam = cfg.camera_intrinsics()
    target = np.mean([T[:3, 3] for T in poses[:n]], axis=0)
    pr_light = pr_lighting(streams.rng("light"), target, cfg.pr_lights) if pr else None
    # the camera's state for the scene (both twins of a pair): its own stream
    camera_state = rgb_sensor.draw_state(streams.rng("rgb-sensor"))
    records = []
    for v, view in enumerate(views):
        T_cam_world = inv_T(view.T_world_cam)
        lighting = pr_light if pr_light is not None else \
            dr_lighting(streams.rng("light", v), target, cfg.dr_lights)
        if not cfg.shadows:
            lighting = dataclasses.replace(lighting, shadows=False)
        if pr:  # headroom for the camera: it, not the drawn image, clips (DR keeps its
            # background photos' exposure against its lights)
            lighting = rgb_sensor.drawn_lighting(lighting, cfg.rgb_sensor, target)
        bg, bg_kind = None, "room"
        if not pr:
            bg, bg_kind = textures.background(streams.rng("background", v), cam.width,
                                              cam.height, ctx.photos)
        if ctx.drawer is None:
            shaded = shade.render(cam, T_cam_world, lighting, streams.rng("shade", v),
                                  cfg.supersample, bg)
        else:  # another drawer draws the colour: the labels need the pixel centres' rays only
            assert isinstance(shade, RecordedScene)
            shaded = shade.labels(cam, T_cam_world, cfg.depth_noise != "none")
        if view.labels is None:  # labels from the rays through the pixel centres
            out = RenderOutput(shaded.rgb, shaded.depth, shaded.tag, shaded.part)
            objects = ViewObjects(models, [T_cam_world @ T for T in poses[:n]], cam.K,
                                  cam.width, cam.height)
            view.labels = label_view(ctx.completer, objects, out).instances()
            view.info["object_share"] = float((shaded.tag > 0).mean())
        rgb = shaded.rgb
        im_id = im0 + v
        drawn: dict = {}
        if ctx.drawer is not None:  # only the colour image changes
            rgb, drawn = _drawn(ctx.drawer, shade, cam, T_cam_world, lighting, bg, shaded.tag,
                                streams, im_id)
        # the camera's look, on whichever drawer's image (its own streams)
        rgb, camera_look = rgb_sensor.apply(rgb, cfg.rgb_sensor, streams.rng("rgb-sensor", v),
                                            cam.K, rgb_sensor.illuminant_of(lighting),
                                            camera_state)
        sensor = None
        if cfg.sensor_effects and not pr:  # DR augmentation, on top of the camera's look
            rgb, sensor = sensor_effects(rgb, streams.rng("sensor", v))
        depth = depth_noise.apply(shaded.depth, cam.K, cfg.depth_noise, streams.rng("noise", v),
                                  depth_noise.Surface(shaded.albedo, shaded.specular),
                                  streams.rng("noise-pattern"))
        bop_visib = None
        if cfg.bop_visib_delta is not None:  # BOP's depth rule, on the depth as stored
            stored = depth_png(depth, DEPTH_SCALE).astype(np.float64) * DEPTH_SCALE
            bop_visib = [ctx.completer.depth_rule_visible(
                lab.amodal, m, lab.T_cam_obj, cam.K, stored, cfg.bop_visib_delta)
                if lab.amodal is not None else lab.mask
                for lab, m in zip(view.labels, models, strict=True)]
        frame = Frame(index * cfg.images_per_scene + im_id, index, im_id, cam, view.labels,
                      bop.frame_paths(cfg.split, index, im_id, cfg.image_format), cfg.split,
                      rgb, depth, DEPTH_SCALE, bop_visib)
        rec = write_frame(ctx.out, frame, ctx.formats, ctx.mask_format, ctx.writer)
        rec.update({"T_cam_world": pose_list(T_cam_world), "camera": view.info,
                    "style": style, "background": bg_kind, "surfaces": surfaces,
                    "lights": len(lighting.lights)})
        if camera_look is not None:
            rec["rgb_sensor"] = camera_look
        if sensor is not None:
            rec["sensor"] = sensor
        cast(dict, rec).update(drawn)  # the drawer's index check
        records.append(rec)
    return records


def _drawn(drawer: Drawer, shade: ShadeScene, cam: Camera, T_cam_world: np.ndarray,
           lighting: Lighting, bg: np.ndarray | None, tags: np.ndarray, streams: Streams,
           im_id: int) -> tuple[np.ndarray, dict]:
    """The colour image of `drawer` (Cycles, pybullet) and what its record keeps: how well
    its own object index agrees with the ray-cast tags away from edges."""
    assert isinstance(shade, RecordedScene)
    seed = int(streams.seed_sequence(drawer.name, im_id).generate_state(1)[0])
    img = drawer.draw(shade, cam, T_cam_world, lighting, seed, bg)
    extra: dict = {f"{drawer.name}_index_agreement": index_agreement(img.object_index, tags)}
    if isinstance(drawer, pybullet_drawer.PybulletDrawer):
        extra["pybullet_backend"] = drawer.used
    return img.rgb, extra


FLOOR_CLUTTER = ("cable", "cable_long", "magazine", "carton", "book_thick")


def floor_clutter(ctx: Context, room: Room, rng: np.random.Generator
                   ) -> list[tuple[ObjectModel, np.ndarray]]:
    """0-4 things lying flat on the floor around the table (cables, a magazine, boxes):
    turned about the vertical only, resting on their largest face, as a plane holds them."""
    out = []
    byname = {m.name: m for m in ctx.clutter}
    t = room.table + np.array([-0.1, -0.1, 0.1, 0.1])
    for _ in range(int(rng.integers(0, 5))):
        m = byname[f"clutter_{FLOOR_CLUTTER[int(rng.integers(len(FLOOR_CLUTTER)))]}"]
        yaw = rng.uniform(0, 2 * np.pi)
        for _try in range(10):
            xy = rng.uniform(room.room[:2] + 0.3, room.room[2:] - 0.3)
            if not (t[0] < xy[0] < t[2] and t[1] < xy[1] < t[3]):
                z = room.floor_z - float(m.mesh.bounds[0, 2])
                out.append((m, make_T(rot_z(yaw), np.array([xy[0], xy[1], z]))))
                break
    return out


def _flying(rng: np.random.Generator, k: int, support: Support) -> list[np.ndarray]:
    """Poses of k distractors in mid-air above the support (Tremblay et al. 2018)."""
    sx, sy = support.size
    return [make_T(random_rotation(rng), np.array([rng.uniform(-0.4, 0.4) * sx,
                                                   rng.uniform(-0.4, 0.4) * sy,
                                                   rng.uniform(0.12, 0.35)]))
            for _ in range(k)]


def work(ctx: Context, index: int, streams: Streams) -> SceneRecord:
    cfg = ctx.cfg
    style = cfg.style(index)
    rng = streams.rng("layout")
    n = int(rng.integers(cfg.objects_per_scene[0], cfg.objects_per_scene[1] + 1))
    models = [ctx.models[cfg.objects[int(k)]] for k in rng.integers(0, len(cfg.objects), n)]
    dist: list[ObjectModel] = []
    flying: list[ObjectModel] = []
    crng = streams.rng("clutter")
    nc = int(crng.integers(cfg.clutter_per_scene[0], cfg.clutter_per_scene[1] + 1))
    kinds = {m.name: m for m in ctx.clutter}
    pool = [kinds[f"clutter_{n}"] for n in cfg.clutter_kinds]
    clutter = [pool[int(k)] for k in crng.integers(0, len(pool), nc)] \
        if cfg.support == "table" else []  # a bin holds only its objects
    if style != "pr":
        nd = int(rng.integers(cfg.distractors_per_scene[0], cfg.distractors_per_scene[1] + 1))
        dist = [ctx.distractors[int(k)] for k in rng.integers(0, len(ctx.distractors), nd)]
        nf = int(rng.integers(cfg.flying_distractors[0], cfg.flying_distractors[1] + 1))
        flying = [ctx.distractors[int(k)] for k in rng.integers(0, len(ctx.distractors), nf)]
    try:
        room = draw_room(ctx.physics.support, streams.rng("room"), cfg.furniture)
        mode = cfg.placement_for(style)  # a drop keeps its stream of earlier versions
        drop = place(ctx.physics, models + dist,
                     streams.rng("physics" if mode == "drop" else "placement"), mode,
                     settle=n, clutter=clutter, table=room.table if cfg.furniture else None)
    except RuntimeError as e:
        raise InputError(f"scene {index}: {e}") from None
    if flying:
        drop.poses = drop.poses + _flying(streams.rng("flying"), len(flying), ctx.physics.support)
        dist = dist + flying
    clutter = [clutter[k] for k in drop.kept]
    placed = list(zip(clutter, drop.clutter, strict=True))
    floor = floor_clutter(ctx, room, streams.rng("floor")) \
        if cfg.furniture and style != "dr" else []
    placed += floor
    variants = ("pr", "dr") if style == "pair" else (style,)
    # the first style's scene also places the cameras (a pair's DR twin has no walls and
    # the same furniture: nothing in it hides what the PR view shows)
    looks = [shade_scene(ctx, streams.rng("look", int(v == "pr")), v == "pr", models, dist,
                         drop.poses, room, placed) for v in variants[:1]]
    target = np.mean([T[:3, 3] for T in drop.poses[:n]], axis=0)
    placing = cfg.furniture or cfg.object_share is not None
    cam = cfg.camera_intrinsics()
    views = [_View(*sample_camera(cfg.camera, target, streams.rng("camera", v),
                                  looks[0][0] if placing else None, cam, cfg.object_share))
             for v in range(cfg.views)]
    records: list[FrameRecord] = []
    for k, variant in enumerate(variants):
        if k == len(looks):
            looks.append(shade_scene(ctx, streams.rng("look", int(variant == "pr")),
                                     variant == "pr", models, dist, drop.poses,
                                     room, placed))
        records += _variant(ctx, index, streams, variant, models, looks[k], drop.poses, views,
                            k * cfg.views)
    if style == "pair":
        for v in range(cfg.views):
            records[v]["pair_im_id"] = cfg.views + v
            records[cfg.views + v]["pair_im_id"] = v
    for fmt in ctx.formats:
        if fmt.scene is not None:
            fmt.scene(ctx.out, index, models, drop.poses[:n],
                      [(cam, view.T_world_cam) for view in views])
    ctx.writer.wait()  # every file of the scene is on disk before its done record
    return {"index": index, "scene_id": index, "style": style,
            "objects": [m.name for m in models], "distractors": [m.name for m in dist],
            "clutter": [m.name for m in clutter], "floor_clutter": [m.name for m, _ in floor],
            "physics": {"steps": drop.steps, "attempts": drop.attempts,
                        "rest_motion_m": drop.rest_motion_m,
                        "rest_rotation_deg": drop.rest_rotation_deg},
            "T_world_objs": [pose_list(T) for T in drop.poses[:n]],
            "placement": mode, "rest": drop.rest, "views": records}


def _hist(values: list[float], lo: float, hi: float, bins: int = 10) -> dict:
    if not values:
        return {"n": 0}
    counts, edges = np.histogram(values, bins=bins, range=(lo, hi) if hi > lo else None)
    return {"n": len(values), "min": float(np.min(values)), "mean": float(np.mean(values)),
            "max": float(np.max(values)), "bins": [float(e) for e in edges],
            "counts": [int(c) for c in counts]}


def _resting(scenes: list[dict]) -> dict:
    """Shares of objects standing, lying and leaning, per placement of their scenes."""
    out: dict[str, dict] = {}
    for mode in sorted({s["placement"] for s in scenes}):
        states = [r["state"] for s in scenes if s["placement"] == mode for r in s["rest"]]
        out[mode] = {"n": len(states), **{k: round(states.count(k) / max(len(states), 1), 4)
                                          for k in ("standing", "lying", "leaning")}}
    return out


class SceneStats:
    """What the manifest reports about the scenes actually rendered."""

    def __init__(self, cfg: RenderConfig, seed: int) -> None:
        self.cfg, self.seed = cfg, seed
        self.scenes: list[dict] = []
        self.cams: dict[str, list[float]] = {"yaw_deg": [], "pitch_deg": [], "distance_m": [],
                                             "roll_deg": []}
        self.visib: list[float] = []
        self.pairs: list[list[int]] = []
        self.index_agreement: list[float] = []  # the drawer's object index vs the masks
        self.backends: set[str] = set()  # pybullet: the backends the workers used

    def frames(self, scene_records):  # noqa: ANN001, ANN201 - iterable of frame records
        for sr in scene_records:
            self.scenes.append({"scene_id": sr["scene_id"], "seed": [self.seed, sr["index"]],
                                "style": sr["style"], "objects": sr["objects"],
                                "distractors": sr["distractors"],
                                "clutter": sr.get("clutter", []), "physics": sr["physics"],
                                "placement": sr.get("placement", "drop"),
                                "rest": sr.get("rest", [])})
            for rec in sr["views"]:
                key = f"{self.cfg.renderer}_index_agreement"
                if key in rec:
                    self.index_agreement.append(cast(dict, rec)[key])
                if "pybullet_backend" in rec:
                    self.backends.add(rec["pybullet_backend"])
                if "pair_im_id" in rec and rec["pair_im_id"] > rec["im_id"]:
                    self.pairs.append([rec["scene_id"], rec["im_id"], rec["pair_im_id"]])
                if rec.get("pair_im_id", rec["im_id"]) >= rec["im_id"]:  # a pair counts once
                    for k, v in rec["camera"].items():
                        self.cams.setdefault(k, []).append(v)
                    self.visib += [i["visib_fract"] for i in rec["instances"]
                                   if i["visib_fract"] is not None]
                yield rec

    def as_dict(self) -> dict:
        c = self.cfg.camera
        return {"scenes": self.scenes,
                "styles": {s: sum(x["style"] == s for x in self.scenes)
                           for s in ("pr", "dr", "pair")},
                "camera": {"yaw_deg": _hist(self.cams["yaw_deg"], *c.yaw_deg),
                           "pitch_deg": _hist(self.cams["pitch_deg"], *c.pitch_deg),
                           "distance_m": _hist(self.cams["distance_m"], *c.distance),
                           "roll_deg": _hist(self.cams["roll_deg"], -c.roll_jitter_deg,
                                             c.roll_jitter_deg)},
                "visib_fract": _hist(self.visib, 0.0, 1.0),
                "object_share": _hist(self.cams.get("object_share", []), 0.0, 1.0),
                "clutter_per_scene": _hist([len(s["clutter"]) for s in self.scenes],
                                           *self.cfg.clutter_per_scene,
                                           bins=max(1, self.cfg.clutter_per_scene[1] -
                                                    self.cfg.clutter_per_scene[0])),
                "resting": _resting(self.scenes),
                "pairs": self.pairs,
                **({f"{self.cfg.renderer}_index_agreement":
                    _hist(self.index_agreement, 0.9, 1.0)} if self.index_agreement else {}),
                "physics": {"max_rest_motion_m": max((s["physics"]["rest_motion_m"]
                                                      for s in self.scenes), default=None),
                            "max_attempts": max((s["physics"]["attempts"]
                                                 for s in self.scenes), default=None)}}


def renderer_info(cfg: RenderConfig, backends: set[str] | None = None) -> dict:
    """What made the colour images (dataset.json "renderer"); `backends`: the pybullet
    backends the workers used."""
    if cfg.renderer == "pybullet":
        p = cfg.pybullet
        return {"name": "pybullet", "backend": p.backend, "used": sorted(backends or ()),
                "supersample": p.supersample, "shadows": cfg.shadows,
                "pybullet_version": pybullet_drawer.pybullet_version()}
    if cfg.renderer != "cycles":
        return {"name": "raycast", "supersample": cfg.supersample, "shadows": cfg.shadows}
    c = cfg.cycles
    return {"name": "cycles", "bpy_version": cycles.bpy_version(), "samples": c.samples,
            "denoiser": c.denoiser, "bounces": c.bounces,
            "adaptive_threshold": c.adaptive_threshold, "hdri": c.hdri or None,
            "hdri_strength": c.hdri_strength, "device": "CPU",
            "seed": "per image: SeedSequence([seed, scene]) child ('cycles', im_id)"}


def run_render(cfg: RenderConfig, out: Path, seed: int, workers: int = 1, resume: bool = False,
        overwrite: bool = False,
               mask_format: MaskFormat = "rle", command: str = "datagen render",
               backend: Backend | None = None) -> dict:
    # everything that can be refused is refused here, before anything is written
    models = load_models(cfg)
    warn_untextured(models)
    get_formats(cfg.formats)
    photos: list[Path] = []
    for folder, what in ((cfg.textures, "texture"), (cfg.backgrounds, "background")):
        if folder:
            photos += textures.checked_photos(Path(folder), what)
    if cfg.renderer == "pybullet":
        pybullet_drawer.check_backend(cfg.pybullet.backend)
    if cfg.renderer == "cycles":
        cycles.require_bpy()
        if cfg.cycles.hdri:
            cycles.check_hdri(Path(cfg.cycles.hdri))
            photos.append(Path(cfg.cycles.hdri))
    ms = list(models.values()) + distractor_models() + clutter_models()
    inputs = {"models": {m.name: m.digest for m in ms},
              "photos": files_digest(photos, content=True)}  # bytes: a time can lie
    job = Job(name="render", out=Path(out), seed=seed, n_items=cfg.scenes,
              config={"render": cfg.model_dump(mode="json"), "seed": seed,
                      "mask_format": mask_format, "inputs": inputs},
              setup=setup, work=work, unit="scenes",
              inputs=(*(Path(p) for p in (cfg.specs or specs_dir(), cfg.backgrounds,
                                          cfg.textures, cfg.cycles.hdri, *cfg.models) if p),
                      *(f for m in ms for f in m.files), *photos))
    with run_job(job, backend or LocalBackend(workers), resume, overwrite) as (records, stats):
        ms = list(models.values())
        scene_stats = SceneStats(cfg, seed)
        cam = cfg.camera_intrinsics()
        manifest = finish(Path(out), scene_stats.frames(records), catalog_of(ms),
                          specs_info(ms), command, seed, cfg.model_dump(mode="json"), cfg.split,
                          cfg.formats, extra=lambda: {"scenes": scene_stats.as_dict(),
                                                      "renderer": renderer_info(
                                                          cfg, scene_stats.backends)},
                          bop_dataset=BopDataset(ms, cam.K, cam.width, cam.height, DEPTH_SCALE,
                                                 cfg.bop_targets),
                          contiguous_ids=cfg.contiguous_ids,
                          libraries=("bpy",) if cfg.renderer == "cycles" else ())
    manifest["run"] = stats
    return manifest
