"""The colour image path-traced by Blender's Cycles (`bpy`, the optional extra
`datagen[cycles]`), from the very scene the ray caster labels.

The scene is the ray caster's own, recorded (`recorded.RecordedScene`: meshes in their local
frames, poses, materials, tags), so the labels, depth and camera placement come from the
ray caster exactly as with the default renderer and only the colour image changes.
`CyclesRenderer` (a `recorded.Drawer`) holds the one Blender session of a worker process: it
builds the Blender scene once per `RecordedScene` and, per view, moves the camera, sets
lights, world and seed,
renders to an uncompressed multilayer EXR and reads it back (Combined RGBA in linear
light, and the object-index pass: each surface's tag, for cross-checking the masks).

Translation:
- meshes keep their UVs (OBJ v up = Blender's) and texture images; box-mapped materials
  (`mapping="box"`: metric coordinates across the dominant axis of the face normal, mirrored
  beyond the image) get the same coordinates as per-corner UVs and a mirroring texture;
- `Material` -> Principled BSDF: base colour (x texture), roughness; specular level s
  (F0 of a dielectric, 0.04 plastic) -> "Specular IOR Level" s / 0.08 (0.5 = F0 0.04);
  s >= 0.3 (the spec schema's metals) -> metallic, ramped over 0.2..0.3;
- `AreaLight` (a sphere of `radius`, irradiance `intensity` at `reference_m`) -> a point
  light of that radius (soft shadows) whose power gives that irradiance (E = P / (4 pi^2 d^2)
  with Blender's watts, checked by a test); its colour as is;
- `Lighting.ambient` -> the world colour (a white diffuse surface open to it shades as the
  ray caster's ambient term), or an HDR image (`hdri`) at `hdri_strength`; `exposure`
  scales the surfaces, as in the ray caster; a background image (DR) is laid under the
  film's alpha in linear light;
- the camera from K exactly: horizontal sensor fit, focal length fx * sensor / W, the
  principal point as lens shift (pixel centres at integer coordinates, OpenCV); fx != fy
  as the whole scene scaled by fy / fx along the camera's y axis (exact for geometry;
  tested against the frame Blender reports and against the masks).

Cycles' random numbers come from `seed` (the caller derives it from its item's streams).
"""

from __future__ import annotations

import importlib.util
import logging
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from datagen.errors import InputError
from datagen.geometry.camera import Camera
from datagen.render.bullet import quiet_fds
from datagen.render.lighting import from_linear
from datagen.render.materials import Material, to_linear
from datagen.render.recorded import Drawn, RecordedScene, Surface, box_uv
from datagen.render.shading import Lighting

log = logging.getLogger(__name__)

INSTALL = "pip install 'datagen[cycles]' (Blender's bpy module and OpenEXR, CPython 3.11)"
SENSOR_MM = 36.0
HDRI_EXTS = (".hdr", ".exr", ".png", ".jpg", ".jpeg", ".tif", ".tiff")


def bpy_version() -> str | None:
    """The installed bpy's version, without importing it (None: not installed)."""
    if importlib.util.find_spec("bpy") is None:
        return None
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("bpy")
    except PackageNotFoundError:
        return "unknown"


def require_bpy() -> str:
    """bpy's version, or an InputError saying how to install it."""
    v = bpy_version()
    if v is None:
        raise InputError(f"--renderer cycles needs Blender's Python module: {INSTALL}")
    if importlib.util.find_spec("OpenEXR") is None:  # reads Cycles' multilayer EXR back
        raise InputError(f"--renderer cycles needs the OpenEXR module: {INSTALL}")
    return v


def check_hdri(path: Path) -> None:
    """An environment image Blender can read: one line when missing or undecodable."""
    p = Path(path)
    if not p.is_file():
        raise InputError("HDR environment image not found", p)
    if p.suffix.lower() not in HDRI_EXTS:
        raise InputError(f"HDR environment image: unknown type {p.suffix!r}; one of "
                         f"{', '.join(HDRI_EXTS)}", p)
    try:
        if p.suffix.lower() == ".exr":
            ok = any(v.size > 0 for v in read_exr(p).values())
        else:
            import cv2

            img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED | cv2.IMREAD_ANYDEPTH)
            ok = img is not None and img.size > 0
    except (OSError, ValueError, RuntimeError) as e:  # OpenEXR raises RuntimeError
        raise InputError(f"HDR environment image cannot be read ({e})", p) from None
    if not ok:
        raise InputError("HDR environment image does not decode", p)


# -- OpenEXR: read with the OpenEXR package (ASWF's bindings, part of the cycles extra) ----
def read_exr(path: Path) -> dict[str, np.ndarray]:
    """Every channel of an OpenEXR file (each part of a multi-part one), (H, W) each, row 0
    at the top, by its full name ("ViewLayer.Combined.R")."""
    import OpenEXR

    out: dict[str, np.ndarray] = {}
    with OpenEXR.File(str(path), separate_channels=True) as f:
        for part in f.parts:
            for name, ch in part.channels.items():
                out[name] = np.asarray(ch.pixels)
    return out


@dataclass(frozen=True)
class CyclesSettings:
    samples: int = 32
    denoiser: Literal["openimagedenoise", "none"] = "openimagedenoise"
    bounces: int = 4  # max light bounces (diffuse and glossy alike)
    adaptive_threshold: float = 0.05  # 0: no adaptive sampling
    hdri: str = ""  # an environment image instead of the world colour
    hdri_strength: float = 1.0
    threads: int = 0  # 0: every core


@dataclass
class CyclesImage(Drawn):
    """`Drawn` (object_index: Cycles' IndexOB pass) and the linear light behind `rgb`."""

    linear: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3), np.float32))


def principled(material: Material) -> dict[str, Any]:
    """Principled BSDF inputs of a `Material` (see the module docstring)."""
    s = float(material.specular)
    metallic = float(np.clip((s - 0.2) / 0.1, 0.0, 1.0))
    return {"Base Color": (*material.color, 1.0), "Roughness": float(material.roughness),
            "Metallic": metallic, "Specular IOR Level": float(np.clip(s / 0.08, 0.0, 1.0))}


def light_power(intensity: float, reference_m: float) -> float:
    """Blender watts of a point light whose irradiance at `reference_m` is `intensity`
    (a white diffuse surface there, facing it, shades to `intensity` in linear light)."""
    return float(intensity * 4 * np.pi ** 2 * reference_m ** 2)


def camera_params(cam: Camera) -> dict[str, float]:
    """Blender camera settings reproducing K (OpenCV pixel centres: the image spans
    -0.5 .. W - 0.5) with square pixels; `y_scale` = fy / fx is applied to the scene along
    the camera's y axis (Blender 5.0 cannot write a multilayer EXR with non-square pixels,
    and scaling the world is exact for geometry)."""
    K, W, H = cam.K, cam.width, cam.height
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    big = max(W, H)  # Blender's lens shift is in units of the larger side
    return {"lens": fx * SENSOR_MM / W, "sensor_width": SENSOR_MM,
            "shift_x": ((W - 1) / 2 - cx) / big, "shift_y": (cy - (H - 1) / 2) / big,
            "y_scale": fy / fx}


_LIVE: list[object] = [None]  # the CyclesRenderer that owns this process's Blender


class CyclesRenderer:
    """The worker's Blender session. Not thread-safe; one per process: bpy is one global
    Blender, so making another renderer resets it and retires this one."""

    name = "cycles"

    def __init__(self, settings: CyclesSettings) -> None:
        with quiet_fds():  # Blender prints a banner and probes GPU libraries
            import bpy

        self.bpy = bpy
        self.settings = settings
        self._tmp = Path(tempfile.mkdtemp(prefix="datagen-cycles-"))
        import atexit

        atexit.register(self.close)  # the EXR folder goes even if no one calls close()
        self._built: object = None  # the RecordedScene now in Blender
        self._images: dict[int, tuple[np.ndarray, str]] = {}  # id(array) -> (array, image)
        self._serial = 0
        self._hdri: Any = None
        self._lighting: Lighting | None = None
        with quiet_fds():
            bpy.ops.wm.read_factory_settings(use_empty=True)
            self._configure()
        _LIVE[0] = self

    @property
    def live(self) -> bool:
        """False once another CyclesRenderer has reset Blender."""
        return _LIVE[0] is self

    def _configure(self) -> None:
        bpy, s = self.bpy, self.settings
        sc = bpy.context.scene
        sc.render.engine = "CYCLES"
        c = sc.cycles
        c.device = "CPU"
        c.samples = int(s.samples)
        c.use_denoising = s.denoiser != "none"
        if c.use_denoising:
            c.denoiser = "OPENIMAGEDENOISE"
            c.denoising_input_passes = "RGB_ALBEDO_NORMAL"
        c.max_bounces = c.diffuse_bounces = c.glossy_bounces = int(s.bounces)
        c.transmission_bounces = int(s.bounces)
        c.use_animated_seed = False
        c.use_adaptive_sampling = s.adaptive_threshold > 0
        if c.use_adaptive_sampling:
            c.adaptive_threshold = float(s.adaptive_threshold)
            c.adaptive_min_samples = min(8, int(s.samples))
        sc.render.threads_mode = "FIXED" if s.threads else "AUTO"
        if s.threads:
            sc.render.threads = int(s.threads)
        sc.render.resolution_percentage = 100
        sc.render.use_compositing = False
        sc.render.use_sequencer = False
        im = sc.render.image_settings
        im.media_type = "MULTI_LAYER_IMAGE"  # bpy 5: OpenEXR with every pass
        im.file_format = "OPEN_EXR_MULTILAYER"
        im.color_depth = "32"
        im.exr_codec = "ZIP"
        sc.view_layers[0].use_pass_object_index = True
        sc.view_settings.view_transform = "Standard"  # EXR holds linear light regardless
        cam_data = bpy.data.cameras.new("camera")
        cam_data.sensor_fit = "HORIZONTAL"
        cam_data.clip_start, cam_data.clip_end = 0.005, 100.0
        self._cam = bpy.data.objects.new("camera", cam_data)
        sc.collection.objects.link(self._cam)
        sc.camera = self._cam
        sc.render.use_persistent_data = True  # the synced scene and BVH stay between views
        self._root = bpy.data.objects.new("root", None)  # parent of everything but the camera
        sc.collection.objects.link(self._root)
        world = bpy.data.worlds.new("world")
        sc.world = world
        self._world = world

    def close(self) -> None:
        shutil.rmtree(self._tmp, ignore_errors=True)
        import atexit

        atexit.unregister(self.close)

    # -- building ----------------------------------------------------------------------
    def _clear(self) -> None:
        bpy = self.bpy
        objs = [o for o in bpy.data.objects if o is not self._cam and o is not self._root]
        bpy.data.batch_remove(objs)
        bpy.data.batch_remove(list(bpy.data.meshes))
        bpy.data.batch_remove(list(bpy.data.materials))
        bpy.data.batch_remove(list(bpy.data.lights))
        self._lighting = None

    def _drop_unused_images(self, used: set[str]) -> None:
        """Remove the cached texture images the scene just built does not use (room
        textures are made per scene; a mesh's own texture stays while its model does)."""
        bpy = self.bpy
        gone = [k for k, (_, name) in self._images.items() if name not in used]
        bpy.data.batch_remove([bpy.data.images[self._images[k][1]] for k in gone])
        for k in gone:
            del self._images[k]

    def _image(self, arr: np.ndarray) -> Any:
        """A Blender image of an RGB uint8 array (display values), cached by the array."""
        got = self._images.get(id(arr))
        if got is not None and got[0] is arr:
            return self.bpy.data.images[got[1]]
        h, w = arr.shape[:2]
        self._serial += 1
        img = self.bpy.data.images.new(f"tex{self._serial}", w, h, alpha=False)
        img.colorspace_settings.name = "sRGB"  # before the pixels: setting it clears them
        rgba = np.ones((h, w, 4), np.float32)
        rgba[..., :3] = arr[::-1, :, :3] / np.float32(255)  # Blender rows run bottom up
        img.pixels.foreach_set(rgba.ravel())
        self._images[id(arr)] = (arr, img.name)  # wrappers are not stable: keep the name
        return img

    def _material(self, m: Material, cache: dict[int, Any]) -> Any:
        if id(m) in cache:
            return cache[id(m)]
        bpy = self.bpy
        mat = bpy.data.materials.new(m.name)
        nt = mat.node_tree
        bsdf = next(n for n in nt.nodes if n.type == "BSDF_PRINCIPLED")
        for k, v in principled(m).items():
            bsdf.inputs[k].default_value = v
        if m.image is not None:
            tex = nt.nodes.new("ShaderNodeTexImage")
            tex.image = self._image(m.image)
            tex.interpolation = "Linear"
            tex.extension = "REPEAT" if m.mapping == "uv" else "MIRROR"
            if tuple(m.color) == (1.0, 1.0, 1.0):
                nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
            else:
                mix = nt.nodes.new("ShaderNodeMix")
                mix.data_type, mix.blend_type = "RGBA", "MULTIPLY"
                mix.inputs["Factor"].default_value = 1.0
                mix.inputs[7].default_value = (*m.color, 1.0)  # B (RGBA)
                nt.links.new(tex.outputs["Color"], mix.inputs[6])  # A (RGBA)
                nt.links.new(mix.outputs[2], bsdf.inputs["Base Color"])
        cache[id(m)] = (mat, m)  # keep m alive: its id names it
        return cache[id(m)]

    def _mesh(self, k: int, s: Surface) -> Any:
        bpy = self.bpy
        v = np.asarray(s.vertices, np.float32)
        f = np.asarray(s.faces, np.int32)
        me = bpy.data.meshes.new(f"mesh{k}")
        me.vertices.add(len(v))
        me.vertices.foreach_set("co", v.ravel())
        me.loops.add(f.size)
        me.loops.foreach_set("vertex_index", f.ravel())
        me.polygons.add(len(f))
        me.polygons.foreach_set("loop_start", np.arange(0, f.size, 3, dtype=np.int32))
        uv = None
        if s.material.image is not None:
            uv = s.uv[f.ravel()] if s.material.mapping == "uv" and s.uv is not None else \
                box_uv(np.asarray(s.vertices, np.float64), f, s.material)
        if uv is not None:
            layer = me.uv_layers.new(name="UV")
            layer.data.foreach_set("uv", np.asarray(uv, np.float32).ravel())
        me.update(calc_edges=True)
        # set both ways: a new mesh without the sharp_face attribute is smooth (bpy >= 4.1)
        me.polygons.foreach_set("use_smooth", np.full(len(f), s.vertex_normals is not None))
        return me

    def _build(self, scene: RecordedScene) -> None:
        from mathutils import Matrix

        bpy = self.bpy
        self._clear()
        col = bpy.context.scene.collection
        mats: dict[int, Any] = {}
        for k, s in enumerate(scene.surfaces):
            me = self._mesh(k, s)
            me.materials.append(self._material(s.material, mats)[0])
            ob = bpy.data.objects.new(f"surface{k}", me)
            ob.parent = self._root
            ob.matrix_basis = Matrix(s.T_world_local.tolist())
            ob.pass_index = int(s.tag)
            col.objects.link(ob)
        self._drop_unused_images({self._images[id(s.material.image)][1]
                                  for s in scene.surfaces if s.material.image is not None})
        self._built = scene

    def _set_world(self, lighting: Lighting) -> None:
        nt = self._world.node_tree
        bg = next(n for n in nt.nodes if n.type == "BACKGROUND")
        s = self.settings
        if s.hdri:
            if self._hdri is None:
                self._hdri = self.bpy.data.images.load(str(Path(s.hdri).absolute()))
                env = nt.nodes.new("ShaderNodeTexEnvironment")
                env.image = self._hdri
                nt.links.new(env.outputs["Color"], bg.inputs["Color"])
            bg.inputs["Strength"].default_value = float(s.hdri_strength)
        else:
            bg.inputs["Color"].default_value = (*lighting.ambient, 1.0)
            bg.inputs["Strength"].default_value = 1.0

    def _set_lights(self, lighting: Lighting) -> None:
        if lighting == self._lighting:
            return
        bpy = self.bpy
        bpy.data.batch_remove([o for o in bpy.data.objects if o.type == "LIGHT"])
        bpy.data.batch_remove(list(bpy.data.lights))
        for k, li in enumerate(lighting.lights):
            data = bpy.data.lights.new(f"light{k}", "POINT")
            data.energy = light_power(li.intensity, li.reference_m)
            data.color = li.color
            data.shadow_soft_size = float(li.radius)
            data.use_shadow = lighting.shadows
            ob = bpy.data.objects.new(f"light{k}", data)
            ob.parent = self._root
            ob.location = li.position
            bpy.context.scene.collection.objects.link(ob)
        self._set_world(lighting)
        self._lighting = lighting

    def set_camera(self, cam: Camera, T_cam_world: np.ndarray) -> None:
        from mathutils import Matrix

        sc = self.bpy.context.scene
        p = camera_params(cam)
        d = self._cam.data
        d.lens, d.sensor_width = p["lens"], p["sensor_width"]
        d.shift_x, d.shift_y = p["shift_x"], p["shift_y"]
        sc.render.resolution_x, sc.render.resolution_y = cam.width, cam.height
        T_world_cam = np.linalg.inv(T_cam_world)
        S = np.diag([1.0, p["y_scale"], 1.0, 1.0])
        self._root.matrix_world = Matrix((T_world_cam @ S @ T_cam_world).tolist())
        T_world_cam[:3, :3] = T_world_cam[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # OpenCV->GL
        self._cam.matrix_world = Matrix(T_world_cam.tolist())

    # -- rendering ---------------------------------------------------------------------
    def draw(self, scene: RecordedScene, cam: Camera, T_cam_world: np.ndarray,
             lighting: Lighting, seed: int, background: np.ndarray | None = None
             ) -> CyclesImage:
        """`recorded.Drawer.draw`: `render`."""
        return self.render(scene, cam, T_cam_world, lighting, seed, background)

    def render(self, scene: RecordedScene, cam: Camera, T_cam_world: np.ndarray,
               lighting: Lighting, seed: int, background: np.ndarray | None = None
               ) -> CyclesImage:
        """The colour image of `scene` seen from T_cam_world (OpenCV camera frame), Cycles'
        random numbers from `seed`; `background` (H, W, 3) uint8 where no surface is."""
        import time

        if not self.live:
            raise RuntimeError("this CyclesRenderer was retired: another one was made in the "
                               "same process (bpy is one Blender per process)")
        bpy = self.bpy
        t0 = time.perf_counter()
        if self._built is not scene:
            self._build(scene)
            log.debug("cycles: %d surfaces to Blender in %.2f s", len(scene.surfaces),
                      time.perf_counter() - t0)
        self._set_lights(lighting)
        self.set_camera(cam, T_cam_world)
        sc = bpy.context.scene
        sc.cycles.seed = int(seed) & 0x7FFFFFFF
        sc.render.film_transparent = background is not None
        path = self._tmp / "view.exr"
        sc.render.filepath = str(path)
        t1 = time.perf_counter()
        with quiet_fds():
            bpy.ops.render.render(write_still=True)
        t2 = time.perf_counter()
        ch = read_exr(path)
        layer = next(k.rsplit(".", 2)[0] for k in ch if k.endswith(".Combined.R"))
        rgba = np.stack([ch[f"{layer}.Combined.{c}"] for c in "RGBA"], -1).astype(np.float32)
        lin = rgba[..., :3] * np.float32(lighting.exposure)
        if background is not None:  # premultiplied: the background shows through 1 - alpha
            lin = lin + to_linear(background) * (1.0 - rgba[..., 3:4])
        key = next(k for k in (f"{layer}.Object Index.X", f"{layer}.IndexOB.X") if k in ch)
        index = np.rint(ch[key]).astype(np.int32)
        log.debug("cycles: rendered %dx%d in %.2f s, read back in %.2f s", cam.width,
                  cam.height, t2 - t1, time.perf_counter() - t2)
        return CyclesImage(from_linear(lin), index, lin)

