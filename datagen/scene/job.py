"""`datagen render`: synthetic scenes of objects dropped with physics, PR and DR styles.

One run-layer item is one scene: objects (and, for DR, distractor shapes) are dropped onto a
table or into a bin until at rest; then `views` cameras look at them from sampled yaw, pitch
and distance. Scene i uses `SeedSequence([seed, i])`, so the dataset is the same for any
number of workers and after kill + --resume.

PR ("photorealistic-style", Falling Things): a fixed room (tiled floor, plaster walls, wood
table) with textures shipped as code, one light per scene (varied across scenes), shadows.
DR (domain-randomized): background of a solid colour, a multi-colour grid or a photo, random
textures/colours on the support and on distractors, a random light per view — or
`dr_lights` lights, each rendered and summed in linear light (cost: one render each).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from datagen.errors import InputError
from datagen.geometry.se3 import inv_T, look_at, make_T
from datagen.io import bop
from datagen.io.dataset import catalog_of, finish, specs_info
from datagen.io.masks import BackgroundWriter
from datagen.io.records import frame_record, pose_list
from datagen.labels.amodal import AmodalCompleter
from datagen.labels.instances import instance_labels
from datagen.paths import meshes_dir, specs_dir
from datagen.render.lighting import Light
from datagen.render.pybullet_backend import Renderer
from datagen.run.runner import Job, LocalBackend, run_job
from datagen.scene import depth_noise, textures
from datagen.scene.config import RenderConfig
from datagen.scene.physics import Physics, Support
from datagen.specs.load import ObjectModel, load_named, simple_model

log = logging.getLogger(__name__)
SPLIT = "train"
DEPTH_SCALE = 0.1
DISTRACTORS = ("box", "cylinder", "sphere", "cone", "capsule", "torus")
DISTRACTOR_ID = 900  # distractors are not annotated; ids only name their bodies


def load_models(cfg: RenderConfig) -> dict[str, ObjectModel]:
    return load_named(Path(cfg.specs) if cfg.specs else specs_dir(), cfg.objects,
                      [Path(m) for m in cfg.models])


def distractor_models() -> list[ObjectModel]:
    return [simple_model(f"distractor_{n}", DISTRACTOR_ID + k,
                         meshes_dir() / "distractors" / f"{n}.obj")
            for k, n in enumerate(DISTRACTORS)]


@dataclass
class Context:
    cfg: RenderConfig
    out: Path
    renderer: Renderer
    physics: Physics
    models: dict[str, ObjectModel]
    distractors: list[ObjectModel]
    photos: list[Path]
    completer: AmodalCompleter = field(default_factory=AmodalCompleter)
    writer: BackgroundWriter = field(default_factory=BackgroundWriter)
    envs: Environments = field(init=False)

    def __post_init__(self) -> None:
        self.envs = Environments(self.renderer, self.physics.support, self.cfg.support)

    def close(self) -> None:
        self.writer.close()
        self.renderer.close()
        self.physics.close()


def setup(config: dict, out: Path) -> Context:
    cfg = RenderConfig.model_validate(config["render"])
    photos = textures.photos_in(Path(cfg.backgrounds)) if cfg.backgrounds else []
    return Context(cfg, Path(out), Renderer(backend=cfg.renderer, on_cpu="egl"),
                   Physics(Support(cfg.support, cfg.support_size), cfg.max_steps),
                   load_models(cfg), distractor_models(), photos)


# -- environment -------------------------------------------------------------------------------

#: DR texture repeat lengths (m): a small set, so a support with a given texture and repeat
#: is built once per worker and reused (building one and uploading its texture costs more
#: than a view's labels)
DR_PERIODS = (0.1, 0.15, 0.2, 0.3, 0.45, 0.6)
ENV_CACHE = 8  # environments kept per worker (the PR room and the latest DR supports)


class Environments:
    """The room (PR) or the support (DR) of the current scene: renderer bodies that occlude
    but are no instances. Each distinct environment is built once and parked (moved out of
    sight) while another scene is drawn; the least recently used beyond ENV_CACHE are
    removed. Parked bodies are out of every view (with TinyRenderer the images are
    byte-identical either way; EGL see docs/usage.md), and a few parked boxes cost little
    draw time, unlike parked meshes (Renderer.bodies_for)."""

    def __init__(self, renderer: Renderer, support: Support, support_kind: str) -> None:
        self.r, self.support, self.kind = renderer, support, support_kind
        self.built: dict[tuple, list[tuple[int, np.ndarray]]] = {}  # key -> (uid, T_world)
        self.shown: tuple | None = None

    def _boxes(self, rgba, texture: Path | None, period: float):  # noqa: ANN001, ANN202
        out = []
        for half, centre in self.support.boxes():
            T = make_T(np.eye(3), centre)
            out.append((self.r.add_box(half.tolist(), T, rgba, texture, period), T))
        return out

    def _room(self) -> list[tuple[int, np.ndarray]]:
        tex = textures.pr_textures()
        bodies = self._boxes((1, 1, 1, 1), tex["table"] if self.kind == "table" else None, 0.5)
        if self.kind == "bin":
            for u, _ in bodies:
                self.r.set_body_color(u, (0.25, 0.45, 0.75, 1.0))
        floor_z, half = -0.75, 2.5
        T = make_T(np.eye(3), np.array([0, 0, floor_z - 0.01]))
        bodies.append((self.r.add_box((half, half, 0.01), T, (1, 1, 1, 1), tex["floor"], 1.0), T))
        for x, y, hx, hy in ((half, 0, 0.01, half), (-half, 0, 0.01, half),
                             (0, half, half, 0.01), (0, -half, half, 0.01)):
            T = make_T(np.eye(3), np.array([x, y, floor_z + 1.4]))
            bodies.append((self.r.add_box((hx, hy, 1.4), T, (1, 1, 1, 1), tex["wall"], 1.0), T))
        return bodies

    def show(self, pr: bool, rng: np.random.Generator) -> None:
        """Draw this scene's environment (and park the previous one). DR draws its random
        choices from `rng` in the same order whether or not the support is cached."""
        colour = None
        if pr:
            key: tuple = ("pr",)
        else:
            use_tex = rng.random() < 0.6
            colour = (*rng.uniform(0.1, 0.95, 3), 1.0)
            tex = textures.dr_texture(rng) if use_tex else None
            u = float(rng.uniform(0.1, 0.6))
            period = min(DR_PERIODS, key=lambda p: abs(p - u))
            key = ("dr", str(tex), period) if tex is not None else ("dr", None)
        if self.shown is not None and self.shown != key:
            for uid, _ in self.built[self.shown]:
                self.r.set_pose(uid, None)
        if key not in self.built:
            self.built[key] = self._room() if pr else self._boxes(colour, tex, period)
            while len(self.built) > ENV_CACHE:  # dicts keep insertion order: oldest first
                old = next(k for k in self.built if k != key)
                for uid, _ in self.built.pop(old):
                    self.r.remove(uid)
        else:
            self.built[key] = self.built.pop(key)  # most recently used last
            for uid, T in self.built[key]:
                self.r.set_pose(uid, T)
        if key == ("dr", None) and colour is not None:  # untextured: the scene's colour
            for uid, _ in self.built[key]:
                self.r.set_body_color(uid, colour)
        self.shown = key


def scene_light(rng: np.random.Generator, pr: bool) -> Light:
    """PR: a warm-white light from above, shadows on. DR: anything plausible."""
    az = rng.uniform(0, 2 * np.pi)
    el = rng.uniform(np.radians(35), np.radians(75)) if pr else \
        rng.uniform(np.radians(10), np.radians(85))
    d = (float(np.cos(el) * np.cos(az)), float(np.cos(el) * np.sin(az)), float(np.sin(el)))
    if pr:
        t = rng.uniform(0.92, 1.0, 3)
        return Light(direction=d, color=(float(t[0]), float(t[1]), float(t[2])), distance=3.0,
                     ambient=float(rng.uniform(0.45, 0.65)),
                     diffuse=float(rng.uniform(0.45, 0.65)),
                     specular=float(rng.uniform(0.1, 0.3)), shadow=True,
                     intensity=float(rng.uniform(0.85, 1.15)))
    c = rng.uniform(0.5, 1.0, 3)
    return Light(direction=d, color=(float(c[0]), float(c[1]), float(c[2])),
                 distance=float(rng.uniform(1.0, 4.0)), ambient=float(rng.uniform(0.15, 0.8)),
                 diffuse=float(rng.uniform(0.2, 0.9)), specular=float(rng.uniform(0.0, 0.6)),
                 shadow=bool(rng.random() < 0.5), intensity=float(rng.uniform(0.6, 1.4)))


def sample_camera(cfg: RenderConfig, target: np.ndarray, rng: np.random.Generator
                  ) -> tuple[np.ndarray, dict]:
    """T_world_cam looking at `target` (jittered) and the sampled yaw/pitch/distance/roll."""
    c = cfg.camera
    yaw = rng.uniform(*c.yaw_deg)
    pitch = rng.uniform(*c.pitch_deg)
    dist = rng.uniform(*c.distance)
    roll = rng.uniform(-c.roll_jitter_deg, c.roll_jitter_deg)
    look = target + rng.uniform(-c.target_jitter, c.target_jitter, 3)
    y, p = np.radians(yaw), np.radians(pitch)
    eye = look + dist * np.array([np.cos(p) * np.cos(y), np.cos(p) * np.sin(y), np.sin(p)])
    r = np.radians(roll)
    Rz = np.array([[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]])
    T = look_at(eye, look) @ make_T(Rz, np.zeros(3))
    return T, {"yaw_deg": float(yaw), "pitch_deg": float(pitch), "distance_m": float(dist),
               "roll_deg": float(roll)}


def _dr_lights(rng: np.random.Generator, k: int) -> list[Light]:
    """k random lights whose intensities share one budget: the sum of their renders keeps
    the ambient level of one light and averages the directional parts."""
    lights = [scene_light(rng, pr=False) for _ in range(k)]
    if k == 1:
        return lights
    return [dataclasses.replace(li, intensity=li.intensity / k) for li in lights]


def work(ctx: Context, index: int, rng: np.random.Generator) -> dict:
    cfg = ctx.cfg
    pr = cfg.is_pr(index)
    n = int(rng.integers(cfg.objects_per_scene[0], cfg.objects_per_scene[1] + 1))
    models = [ctx.models[cfg.objects[int(k)]] for k in rng.integers(0, len(cfg.objects), n)]
    dist: list[ObjectModel] = []
    if not pr:
        nd = int(rng.integers(cfg.distractors_per_scene[0], cfg.distractors_per_scene[1] + 1))
        dist = [ctx.distractors[int(k)] for k in rng.integers(0, len(ctx.distractors), nd)]
    try:
        drop = ctx.physics.drop(models + dist, rng, settle=n)
    except RuntimeError as e:
        raise InputError(f"scene {index}: {e}") from None
    ctx.envs.show(pr, rng)
    r = ctx.renderer
    uids = r.bodies_for(models + dist)
    for uid, T in zip(uids, drop.poses, strict=True):
        r.set_pose(uid, T)
    for uid in uids[n:]:  # DR distractors: a random colour
        r.set_body_color(uid, (*rng.uniform(0.05, 1.0, 3), 1.0))
    cam = cfg.camera_intrinsics()
    target = np.mean([T[:3, 3] for T in drop.poses[:n]], axis=0)
    light = scene_light(rng, pr=True) if pr else None
    records, cameras = [], []
    for v in range(cfg.views):
        T_world_cam, cam_info = sample_camera(cfg, target, rng)
        T_cam_world = inv_T(T_world_cam)
        lights = [light] if light is not None else _dr_lights(rng, cfg.dr_lights)
        out = r.render(cam, T_cam_world, uids[:n], lights)  # type: ignore[arg-type]
        T_cam_objs = [T_cam_world @ T for T in drop.poses[:n]]
        amodal = ctx.completer.complete(out, models, T_cam_objs, cam.K)
        labels = instance_labels(out, models, T_cam_objs, amodal)
        rgb = out.rgb
        bg_kind = "room"
        if not pr:
            bg, bg_kind = textures.background(rng, cam.width, cam.height, ctx.photos)
            np.copyto(bg, rgb, where=(out.depth > 0)[..., None])
            rgb = bg
        depth = depth_noise.apply(out.depth, cam.K, cfg.depth_noise, rng)
        files = bop.frame_paths(SPLIT, index, v, cfg.image_format)
        w = ctx.writer
        (w.png if cfg.image_format == "png" else w.jpg)(ctx.out / files["rgb"], rgb[..., ::-1])
        bop.write_frame_images(ctx.out, SPLIT, index, v, labels, depth, DEPTH_SCALE, files,
                               w.png)
        records.append(frame_record(
            index * cfg.views + v, index, v, cam.K, cam.width, cam.height, files, labels,
            DEPTH_SCALE, extra={"T_cam_world": pose_list(T_cam_world), "camera": cam_info,
                                "style": "pr" if pr else "dr", "background": bg_kind,
                                "lights": len(lights)}))
        cameras.append((cam, T_world_cam))
    if "usd" in cfg.formats:
        from datagen.io.usd import write_scene_usd

        write_scene_usd(ctx.out / "usd" / f"{index:06d}.usda", models, drop.poses[:n], cameras)
    ctx.writer.wait()  # every file of the scene is on disk before its done record
    return {"index": index, "scene_id": index, "style": "pr" if pr else "dr",
            "objects": [m.name for m in models], "distractors": [m.name for m in dist],
            "physics": {"steps": drop.steps, "attempts": drop.attempts,
                        "rest_motion_m": drop.rest_motion_m,
                        "rest_rotation_deg": drop.rest_rotation_deg},
            "T_world_objs": [pose_list(T) for T in drop.poses[:n]],
            "views": records}


def _hist(values: list[float], lo: float, hi: float, bins: int = 10) -> dict:
    if not values:
        return {"n": 0}
    counts, edges = np.histogram(values, bins=bins, range=(lo, hi) if hi > lo else None)
    return {"n": len(values), "min": float(np.min(values)), "mean": float(np.mean(values)),
            "max": float(np.max(values)), "bins": [float(e) for e in edges],
            "counts": [int(c) for c in counts]}


class SceneStats:
    """What the manifest reports about the scenes actually rendered."""

    def __init__(self, cfg: RenderConfig, seed: int) -> None:
        self.cfg, self.seed = cfg, seed
        self.scenes: list[dict] = []
        self.cams: dict[str, list[float]] = {"yaw_deg": [], "pitch_deg": [], "distance_m": [],
                                             "roll_deg": []}
        self.visib: list[float] = []

    def frames(self, scene_records):  # noqa: ANN001, ANN201 - iterable of frame records
        for sr in scene_records:
            self.scenes.append({"scene_id": sr["scene_id"], "seed": [self.seed, sr["index"]],
                                "style": sr["style"], "objects": sr["objects"],
                                "distractors": sr["distractors"], "physics": sr["physics"]})
            for rec in sr["views"]:
                for k, v in rec["camera"].items():
                    self.cams[k].append(v)
                self.visib += [i["visib_fract"] for i in rec["instances"]
                               if i["visib_fract"] is not None]
                yield rec

    def as_dict(self) -> dict:
        c = self.cfg.camera
        return {"scenes": self.scenes,
                "styles": {s: sum(x["style"] == s for x in self.scenes) for s in ("pr", "dr")},
                "camera": {"yaw_deg": _hist(self.cams["yaw_deg"], *c.yaw_deg),
                           "pitch_deg": _hist(self.cams["pitch_deg"], *c.pitch_deg),
                           "distance_m": _hist(self.cams["distance_m"], *c.distance),
                           "roll_deg": _hist(self.cams["roll_deg"], -c.roll_jitter_deg,
                                             c.roll_jitter_deg)},
                "visib_fract": _hist(self.visib, 0.0, 1.0),
                "physics": {"max_rest_motion_m": max((s["physics"]["rest_motion_m"]
                                                      for s in self.scenes), default=None),
                            "max_attempts": max((s["physics"]["attempts"]
                                                 for s in self.scenes), default=None)}}


def run_render(cfg: RenderConfig, out: Path, seed: int, workers: int = 1, resume: bool = False,
               mask_format: str = "rle", command: str = "datagen render") -> dict:
    models = load_models(cfg)  # unknown objects fail here, before anything is written
    if cfg.backgrounds:
        folder = Path(cfg.backgrounds)
        if not folder.is_dir():
            raise InputError("background folder not found", folder)
        if not textures.photos_in(folder):
            raise InputError("background folder has no images (.jpg, .png, .bmp)", folder)
    job = Job(name="render", out=Path(out), seed=seed, n_items=cfg.scenes,
              config={"render": cfg.model_dump(mode="json"), "seed": seed,
                      "mask_format": mask_format},
              setup=setup, work=work, unit="scenes")
    records, stats = run_job(job, LocalBackend(workers), resume)
    ms = list(models.values())
    scene_stats = SceneStats(cfg, seed)
    manifest = finish(Path(out), scene_stats.frames(records), catalog_of(ms), specs_info(ms),
                      command, seed, cfg.model_dump(mode="json"), SPLIT,
                      mask_format,  # type: ignore[arg-type]
                      extra=lambda: {"scenes": scene_stats.as_dict(),
                                     "formats": cfg.formats},
                      scene_files=bop.SCENE_FILES)
    manifest["run"] = stats
    return manifest
