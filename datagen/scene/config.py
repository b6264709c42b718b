"""Configuration of `datagen render` (a YAML file, presets and command-line overrides)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    ValidationError,
    model_validator,
)

from datagen.errors import InputError, validation_line
from datagen.geometry.camera import Camera, preset_camera
from datagen.limits import (
    MAX_INSTANCES,
    MAX_ITEMS,
    MAX_VIEWS,
    check_image_size,
    check_intrinsics,
)
from datagen.paths import read_yaml

Style = Literal["pr", "dr", "pair"]
#: the unlabelled clutter meshes (meshes/clutter/, made by meshes/make_meshes.py)
CLUTTER = ("book", "book_thick", "notebook", "magazine", "keyboard", "phone", "remote",
           "cable", "cable_long", "cup", "tumbler", "bottle", "carton", "tall_box", "stone",
           "stone_flat", "monitor")
CLUTTER_DEFAULT = tuple(n for n in CLUTTER
                        if n not in ("cup", "tumbler", "bottle", "carton", "tall_box"))
#: strict numbers: a boolean or a string in a config is refused, not read as 1 or 0
Range = tuple[StrictFloat, StrictFloat]
IntRange = tuple[StrictInt, StrictInt]
Intrinsics = tuple[StrictFloat, StrictFloat, StrictFloat, StrictFloat]


def _ordered(name: str, r: Range) -> None:
    if r[0] > r[1]:
        raise ValueError(f"{name}: min {r[0]} > max {r[1]}")


#: How a person holds the YCB-Video camera (`camera.hold: ycbv`): distance from the objects'
#: centre and elevation above the table, fitted to real YCB-Video clips. Medians: five real
#: clips, 0.92 m and 38 deg (issue 38, from their GT poses; bench/placement.py measures the
#: clips in ../shared/data/ycbv_real). Spreads: the distance is log-normal, sigma 0.25 in
#: log (the two shared clips lie at 0.58 and 1.03 m: a factor 1.8, about +-1.1 sigma); the
#: elevation normal, sigma 10 deg (a hand-held camera swept around a table: 20-55 deg).
#: Both truncated to `camera.distance` / `camera.pitch_deg`, by default the ranges below.
YCBV_DISTANCE_M = 0.92
YCBV_DISTANCE_LOG_SIGMA = 0.25
YCBV_ELEVATION_DEG = 38.0
YCBV_ELEVATION_SIGMA_DEG = 10.0
YCBV_DISTANCE_RANGE = (0.45, 1.8)
YCBV_ELEVATION_RANGE = (15.0, 70.0)


#: m: the nearest a view may be to the point it looks at (the objects' centre): nearer,
#: the camera is inside a YCB object's extent (most are 5-25 cm across) and sees none
MIN_CAMERA_DISTANCE = 0.1


class CameraLimits(BaseModel):
    """Views look at a point near the objects from a sampled yaw, pitch (elevation above the
    support plane) and distance, with a small roll: uniform within the limits (`hold:
    uniform`), or as a person holds the YCB-Video camera (`hold: ycbv`, the default with
    `camera_model: ycbv`), within them."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=False)
    #: None: ycbv with camera_model ycbv, else uniform
    hold: Literal["uniform", "ycbv"] | None = None
    yaw_deg: Range = (0.0, 360.0)
    pitch_deg: Range = (30.0, 75.0)
    distance: Range = (0.55, 0.9)
    roll_jitter_deg: StrictFloat = Field(5.0, ge=0, le=180)
    target_jitter: StrictFloat = Field(0.04, ge=0, le=1, description="m, look-at point around "
                                       "the objects")

    @model_validator(mode="after")
    def _limits(self) -> CameraLimits:
        for name in ("yaw_deg", "pitch_deg", "distance"):
            _ordered(f"camera.{name}", getattr(self, name))
        if not MIN_CAMERA_DISTANCE <= self.distance[0] or self.distance[1] > 9:
            raise ValueError(f"camera.distance must lie in [{MIN_CAMERA_DISTANCE}, 9] metres "
                             "(nearer, the camera is among the objects it looks at; the far "
                             "plane is 10 m)")
        if not (0 < self.pitch_deg[0] and self.pitch_deg[1] < 90):
            raise ValueError("camera.pitch_deg must lie inside (0, 90): views from above the "
                             "support")
        return self


class CyclesConfig(BaseModel):
    """`renderer: cycles`: the colour image path-traced by Blender's Cycles on the CPU
    (datagen.render.cycles); labels, depth and poses stay the ray caster's."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=False)
    samples: StrictInt = Field(32, ge=1, le=4096)  # paths per pixel
    denoiser: Literal["openimagedenoise", "none"] = "openimagedenoise"
    bounces: StrictInt = Field(4, ge=0, le=64)  # max light bounces (diffuse, glossy, transmission)
    #: adaptive sampling: a pixel stops once its noise estimate is below this (after 8
    #: samples); 0 = every pixel takes every sample. 0.05 halves the time of a PR view
    #: (bench/render.py) with no visible change after denoising
    adaptive_threshold: StrictFloat = Field(0.05, ge=0, le=1)
    hdri: str = ""  # an HDR environment image lighting the scene instead of the ambient colour
    hdri_strength: StrictFloat = Field(1.0, ge=0, le=1000)


class PybulletConfig(BaseModel):
    """`renderer: pybullet`: the colour image drawn by pybullet (datagen.render.pybullet_drawer)
    from the same scene; labels, depth and poses stay the ray caster's."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)
    #: auto: EGL where its plugin loads and draws, else TinyRenderer
    backend: Literal["auto", "egl", "tiny"] = "auto"
    #: colour samples per pixel along each axis over the whole image (1 = none)
    supersample: StrictInt = Field(1, ge=1, le=4)


class RenderConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=False)

    #: mix: even scenes PR, odd scenes DR; pair: every scene and camera twice, PR and DR,
    #: with identical labels
    preset: Literal["pr", "dr", "mix", "pair"] = "mix"
    objects: list[str] = Field(default_factory=lambda: ["mallet", "spatula", "wooden_spoon",
                                                        "screwdriver", "garden_shovel"])
    objects_per_scene: IntRange = (3, 6)
    distractors_per_scene: IntRange = (1, 3)  # DR only
    scenes: StrictInt = Field(4, ge=1, le=MAX_ITEMS)
    views: StrictInt = Field(5, ge=1, le=MAX_VIEWS)
    width: StrictInt = 640
    height: StrictInt = 480
    intrinsics: Intrinsics | None = None  # fx, fy, cx, cy (pixels)
    camera_model: Literal["realsense", "xtion", "zed", "ycbv"] = "realsense"
    camera: CameraLimits = Field(default_factory=CameraLimits)
    support: Literal["table", "bin"] = "table"
    #: how objects come to rest (datagen.scene.placement): drop (physics from random
    #: orientations), upright (each on its natural base), mixed (80 % standing, the rest
    #: lying or leaning: real YCB-Video clips show 82 % standing); auto: mixed for PR and
    #: pair scenes, drop for DR scenes (DR varies what the real world holds fixed)
    placement: Literal["auto", "drop", "upright", "mixed"] = "auto"
    support_size: Range = (0.6, 0.45)
    backgrounds: str = ""  # folder of photos for DR backgrounds
    dr_lights: StrictInt = Field(2, ge=1, le=4)  # DR: area lights per view
    pr_lights: IntRange = (1, 3)  # PR: area lights per scene (a key light, fills)
    #: colour samples per pixel along each axis (1 = none): the colour image is shaded at
    #: this many times the resolution and area-averaged; labels and depth stay native
    supersample: StrictInt = Field(2, ge=1, le=4)
    shadows: StrictBool = True  # soft shadows and ambient occlusion (ray-cast)
    textures: str = ""  # folder of photo textures for the room and DR surfaces
    sensor_effects: StrictBool = False  # DR: random exposure, blur, noise, JPEG quality per view
    #: the colour camera's look on the drawn image (datagen.scene.rgb_sensor), PR and DR:
    #: xtion (fitted to YCB-Video's Asus Xtion: exposure, white balance, noise, optics,
    #: YUV 4:2:2) or none (the image as drawn)
    rgb_sensor: Literal["none", "xtion"] = "xtion"
    flying_distractors: IntRange = (0, 2)  # DR and pair: distractors in mid-air
    #: unlabelled things dropped with the objects (books, a keyboard, cables, cups, boxes,
    #: stones: meshes/clutter), PR and DR; on a table only (a bin holds only its objects)
    clutter_per_scene: IntRange = (2, 8)
    #: which pieces (meshes/clutter/<name>.obj). The default leaves out the cup, tumbler,
    #: bottle, carton and tall box: shaped like the YCB-Video cans and boxes, unlabelled they
    #: teach a depth model to miss the labelled ones (bench/sim2real.py)
    clutter_kinds: list[str] = Field(default_factory=lambda: list(CLUTTER_DEFAULT))
    #: table legs, a wall near the table, cabinets, shelves, side tables, floor boxes
    furniture: StrictBool = True
    #: share of the image labelled objects cover, drawn per view; the camera distance is
    #: set to reach it (within camera.distance). None: the distance as drawn
    object_share: Range | None = (0.1, 0.3)
    depth_noise: Literal["none", "xtion", "kinect", "stereo"] = "none"
    # writers by name (datagen.io.formats): coco views, the BOP tree, a USD stage per scene
    formats: list[Literal["coco", "bop", "usd"]] = Field(
        default_factory=lambda: ["coco", "bop"])  # type: ignore[arg-type]
    image_format: Literal["png", "jpg"] = "jpg"  # JPEG q95 as BOP's PBR sets (PNG: 3x slower)
    specs: str = ""  # folder of part specs; "" = shipped part_specs/
    models: list[str] = Field(default_factory=list)  # extra mesh folders (e.g. YCB models)
    max_steps: StrictInt = Field(2400, ge=10, le=100_000)
    #: the BOP split folder; "" = train_pbr for JPEG images (as BOP's PBR sets), else train
    bop_split: str = Field("", pattern=r"^([a-z][a-z0-9_]{0,31})?$")
    bop_targets: StrictBool = False  # also write test_targets_bop19.json (BOP'19 test targets)
    #: mm: scene_gt_info and mask_visib/ by BOP's depth rule with this delta (bop_toolkit
    #: calc_gt_info; 15, or 5 as BOP's PBR sets) instead of the exact labels; None = exact
    bop_visib_delta: StrictFloat | None = Field(None, gt=0, le=1000)
    contiguous_ids: StrictBool = False  # objects.json category ids 1..C (object_id: the spec id)
    #: the colour image: datagen's ray-cast shading, Cycles path tracing (datagen[cycles]) or
    #: pybullet (EGL / TinyRenderer); labels, depth, poses and the random draws are the same
    #: with all three
    renderer: Literal["raycast", "cycles", "pybullet"] = "raycast"
    cycles: CyclesConfig = Field(default_factory=CyclesConfig)
    pybullet: PybulletConfig = Field(default_factory=PybulletConfig)

    @model_validator(mode="after")
    def _check(self) -> RenderConfig:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"resolution {self.width}x{self.height}: width and height must "
                             "be positive")
        try:
            check_image_size(self.width, self.height, what="resolution")
        except InputError as e:
            raise ValueError(e.problem) from None
        lo, hi = self.objects_per_scene
        if lo < 1:
            raise ValueError("objects_per_scene: at least 1 object per scene")
        if lo > hi:
            raise ValueError(f"objects_per_scene: min {lo} > max {hi}")
        if hi > MAX_INSTANCES:
            raise ValueError(f"objects_per_scene: at most {MAX_INSTANCES} objects per scene")
        for name in ("pr_lights", "flying_distractors"):
            a, b = getattr(self, name)
            if a < 0 or a > b or b > (4 if name == "pr_lights" else 16):
                raise ValueError(f"{name}: need 0 <= min <= max <= "
                                 f"{4 if name == 'pr_lights' else 16}, got {a}, {b}")
        if self.pr_lights[1] < 1:
            raise ValueError("pr_lights: at least one light")
        for name in ("distractors_per_scene", "clutter_per_scene"):
            d0, d1 = getattr(self, name)
            if d0 < 0 or d0 > d1 or d1 > 32:
                raise ValueError(f"{name}: need 0 <= min <= max <= 32, got {d0}, {d1}")
        unknown = sorted(set(self.clutter_kinds) - set(CLUTTER))
        if unknown:
            raise ValueError(f"clutter_kinds: unknown {unknown[0]!r}; one of "
                             f"{', '.join(CLUTTER)}")
        if not self.clutter_kinds and self.clutter_per_scene[1] > 0:
            raise ValueError("clutter_kinds is empty: set clutter_per_scene: [0, 0] for none")
        if self.object_share is not None:
            a, b = self.object_share
            if not 0 < a <= b < 1:
                raise ValueError(f"object_share: need 0 < min <= max < 1, got {a}, {b}")
        if not self.objects:
            raise ValueError("objects: the list is empty")
        if self.intrinsics is not None:
            try:
                check_intrinsics(*self.intrinsics, self.width, self.height)
            except InputError as e:
                raise ValueError(e.problem) from None
        if not all(0 < v <= 10 for v in self.support_size):
            raise ValueError("support_size must lie in (0, 10] metres")
        self._resolve_hold()
        if self.cycles.hdri and self.renderer != "cycles":
            raise ValueError("cycles.hdri (--hdri) lights Cycles renders only: add --renderer "
                             "cycles")
        return self

    def _resolve_hold(self) -> None:
        """`camera.hold` unset: `ycbv` for the YCB-Video camera, `uniform` for the others.
        With `ycbv` (implied or given) the camera is held as in the real clips, with their
        distance and elevation ranges unless `camera` names its own, and without
        `object_share` moving the distance unless it is set: stating the default hold
        changes nothing."""
        hold = self.camera.hold or ("ycbv" if self.camera_model == "ycbv" else "uniform")
        if hold == "uniform":
            self.camera = self.camera.model_copy(update={"hold": "uniform"})
            return
        given = self.camera.model_fields_set - {"hold"}
        update: dict = {"hold": "ycbv"}
        if "distance" not in given:
            update["distance"] = YCBV_DISTANCE_RANGE
        if "pitch_deg" not in given:
            update["pitch_deg"] = YCBV_ELEVATION_RANGE
        self.camera = self.camera.model_copy(update=update)
        if "object_share" not in self.model_fields_set:
            self.object_share = None

    def camera_intrinsics(self) -> Camera:
        if self.intrinsics is not None:
            return Camera.from_fxfy(*self.intrinsics, self.width, self.height)
        return preset_camera(self.camera_model, self.width, self.height)

    @property
    def split(self) -> str:
        """The BOP split folder the images and scene files go in."""
        return self.bop_split or ("train_pbr" if self.image_format == "jpg" else "train")

    @property
    def images_per_scene(self) -> int:
        return self.views * (2 if self.preset == "pair" else 1)

    def placement_for(self, style: Style) -> Literal["drop", "upright", "mixed"]:
        """The placement of a scene of this style (`placement: auto` resolved)."""
        if self.placement != "auto":
            return self.placement
        return "drop" if style == "dr" else "mixed"

    def style(self, scene: int) -> Style:
        if self.preset == "mix":
            return "pr" if scene % 2 == 0 else "dr"
        return self.preset


def load_config(path: Path | None, overrides: dict) -> RenderConfig:
    """A YAML config (optional) with command-line `overrides` on top; one-line errors."""
    raw: dict = {}
    if path is not None:
        loaded = read_yaml(path, "config file") or {}
        if not isinstance(loaded, dict):
            raise InputError("config must be a YAML mapping", path)
        raw = loaded
    merged = {**raw, **{k: v for k, v in overrides.items() if v is not None}}
    for key in ("camera", "cycles", "pybullet"):  # nested: the options replace single entries
        if isinstance(raw.get(key), dict) and overrides.get(key) is not None:
            merged[key] = {**raw[key], **overrides[key]}
    try:
        cfg = RenderConfig.model_validate(merged)
    except ValidationError as e:
        raise InputError(validation_line(e), path) from None
    # folders as absolute paths: workers (Ray tasks on other nodes) run elsewhere
    absolute = {k: str(Path(getattr(cfg, k)).absolute()) for k in ("specs", "backgrounds",
                                                                    "textures")
                if getattr(cfg, k)}
    update: dict = dict(absolute)
    if cfg.cycles.hdri:
        update["cycles"] = cfg.cycles.model_copy(
            update={"hdri": str(Path(cfg.cycles.hdri).absolute())})
    return cfg.model_copy(update={**update,
                                  "models": [str(Path(m).absolute()) for m in cfg.models]})


if __name__ == "__main__":  # rewrite the defaults the CLI shows (datagen/data/*.json)
    import json
    from pathlib import Path

    Path(__file__).parents[1].joinpath("data", "render_defaults.json").write_text(
        json.dumps(RenderConfig().model_dump(mode="json"), indent=1, sort_keys=True) + "\n")
