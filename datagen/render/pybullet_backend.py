"""pybullet label renderer: one client per process; EGL when it works on a GPU, TinyRenderer
otherwise (also when EGL is Mesa's CPU rasterizer, which is slower than TinyRenderer there).

Each object is one multibody whose links are its parts (link i = part i, link frame = object
frame), so one `getCameraImage` returns RGB, depth and (object, part) segmentation that agree
pixel for pixel.
"""

from __future__ import annotations

import atexit
import logging
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np

from datagen.geometry.camera import Camera, gl_projection, gl_view, to_gl_list, zbuffer_to_depth
from datagen.geometry.se3 import quat_xyzw_from_R
from datagen.render.assets import part_mesh_files, textured_box_file
from datagen.render.bullet import BulletClient, quiet_fds
from datagen.render.lighting import TO_LINEAR, Light, from_linear
from datagen.render.output import RenderOutput
from datagen.specs.load import ObjectModel

log = logging.getLogger(__name__)

Backend = Literal["auto", "egl", "tiny"]
HIDDEN_POSITION = (1e5, 1e5, 1e5)  # beyond any far plane: parked bodies are never seen
#: TinyRenderer samples pixel corners, not centres: measured against a ray caster its image
#: sits half a pixel right and up, compensated by moving the principal point (pixels).
TINY_SHIFT = (-0.5, 0.5)
_LINK_SHIFT = 24  # ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX: body + ((link + 1) << 24)


#: GL_RENDERER names of Mesa's CPU rasterizers: there TinyRenderer is faster and
#: single-threaded (so worker processes scale), and "auto" prefers it
SOFTWARE_GL = ("llvmpipe", "softpipe", "swrast")


def _decode_segmentation(seg: np.ndarray, uids: Sequence[int], drawn: np.ndarray,
                         max_body: int) -> tuple[np.ndarray, np.ndarray]:
    """(instance, part) images from pybullet's segmentation buffer, where a pixel is
    body + ((link + 1) << 24), or -1 where nothing is drawn; `uids[i]` -> instance i + 1,
    other bodies -> 0, and part = link + 1 of an instance pixel. `max_body`: the largest
    body id in the client (pybullet reuses the ids of removed bodies, so it stays small).
    uint8 images while body ids and instances fit a byte (always in practice), else int32."""
    h, w = seg.shape
    if sys.byteorder == "little" and max_body < 0xFF and len(uids) < 0xFF:
        # every body id is the buffer's low byte (its second byte is 0) and link + 1 the top
        # byte; -1 (nothing drawn) reads as body 0xFF, which maps to 0. Byte-plane lookups
        # in OpenCV: a quarter of the memory traffic of int32 arithmetic
        lut = np.zeros(256, np.uint8)
        lut[list(uids)] = np.arange(1, len(uids) + 1, dtype=np.uint8)
        planes = np.ascontiguousarray(seg).view(np.uint8).reshape(h, w, 4)
        instance = cv2.LUT(cv2.extractChannel(planes, 0), lut)
        ours = cv2.compare(instance, 0, cv2.CMP_GT)  # 255 on instance pixels
        return instance, cv2.bitwise_and(cv2.extractChannel(planes, 3), ours)
    lut32 = np.zeros(max([*uids, 0]) + 2, dtype=np.int32)  # last entry: "not ours"
    for i, uid in enumerate(uids):
        lut32[uid] = i + 1
    body = np.minimum(seg & ((1 << _LINK_SHIFT) - 1), len(lut32) - 1)
    body[~drawn] = len(lut32) - 1
    instance = np.take(lut32, body)
    part = seg >> _LINK_SHIFT
    part[instance == 0] = 0
    return instance, part


@dataclass
class _Body:
    uid: int
    model_name: str


@dataclass
class Renderer:
    """Owns one pybullet client. Not thread-safe; create one per worker process."""

    backend: Backend = "auto"
    textures: bool = True  # False: flat label colours (labels only; ~13 % faster on a CPU)
    #: with backend "auto" on a CPU rasterizer: "tiny" (faster for objects on an empty
    #: background) or "egl" (faster when floors and walls fill the view), see FACTS
    on_cpu: Literal["tiny", "egl"] = "tiny"
    near: float = 0.01
    far: float = 10.0
    bc: BulletClient = field(init=False, repr=False)
    used: str = field(init=False, default="")
    gl_renderer: str = field(init=False, default="")  # EGL's GL_RENDERER, when probed
    _pool: dict[str, list[_Body]] = field(init=False, default_factory=dict)
    _warm: bool = field(init=False, default=False)  # a full-size image has been drawn
    _max_body: int = field(init=False, default=0)  # largest body id created in this client

    def __post_init__(self) -> None:
        self.bc = BulletClient()
        self.used = "tiny"
        if self.backend in ("auto", "egl"):
            banner: list[str] = []
            if self.bc.load_egl(banner) and self._egl_draws(banner):
                self.gl_renderer = next((ln.split("=", 1)[1].strip() for ln in
                                         "".join(banner).splitlines()
                                         if ln.startswith("GL_RENDERER=")), "")
                software = any(k in self.gl_renderer for k in SOFTWARE_GL)
                if self.backend == "egl" or not software or self.on_cpu == "egl":
                    self.used = "egl"
            elif self.backend == "egl":
                raise RuntimeError("EGL renderer requested but the eglRenderer plugin failed")
            if self.used == "tiny":
                # start from a clean client (a failed or unused plugin may leave state behind)
                self.bc.close()
                self.bc = BulletClient()
        why = f" (EGL is {self.gl_renderer}, a CPU rasterizer)" if self.used == "tiny" and \
            self.gl_renderer else ""
        log.info("pybullet renderer: %s%s", self.used, why)
        atexit.register(self.close)

    def _egl_draws(self, banner: list[str]) -> bool:
        """Self-test: a box in front of the camera must show up in the segmentation."""
        bc = self.bc
        vis = bc.createVisualShape(bc.GEOM_BOX, halfExtents=[0.1, 0.1, 0.1])
        body = bc.createMultiBody(baseVisualShapeIndex=vis, basePosition=[0, 0, 1])
        out = self._raw_render(Camera.from_fxfy(8, 8, 3.5, 3.5, 8, 8), np.eye(4), Light(),
                               banner)
        self._warm = False  # the self-test image does not count
        bc.removeBody(body)
        return bool((out[2] == body).any())

    def close(self) -> None:
        if self.bc.connected:
            self.bc.close()
            atexit.unregister(self.close)

    # -- bodies ---------------------------------------------------------------------------
    def _create_body(self, model: ObjectModel) -> int:
        bc = self.bc
        files = part_mesh_files(model)
        vis_ids = []
        for part, path in zip(model.parts, files, strict=True):
            textured = path.with_suffix(".mtl").exists()
            color = [1.0, 1.0, 1.0, 1.0] if textured else \
                [*model.part_material_color(part.index).tolist(), 1.0]
            vis_ids.append(bc.createVisualShape(bc.GEOM_MESH, fileName=str(path),
                                                rgbaColor=color))
        n = len(vis_ids)
        uid = bc.createMultiBody(
            baseMass=0, baseVisualShapeIndex=-1, basePosition=HIDDEN_POSITION,
            linkMasses=[0] * n, linkCollisionShapeIndices=[-1] * n,
            linkVisualShapeIndices=vis_ids, linkPositions=[[0, 0, 0]] * n,
            linkOrientations=[[0, 0, 0, 1]] * n, linkInertialFramePositions=[[0, 0, 0]] * n,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * n, linkParentIndices=[0] * n,
            linkJointTypes=[bc.JOINT_FIXED] * n, linkJointAxis=[[0, 0, 1]] * n,
        )
        self._max_body = max(self._max_body, uid)
        if not self.textures:
            self.set_colors(uid, [part.color.tolist() for part in model.parts])
        return uid

    # -- environment (bodies that occlude but are not instances) --------------------------
    def add_box(self, half_extents: Sequence[float], T_world_box: np.ndarray,
                rgba: Sequence[float] = (0.8, 0.8, 0.8, 1.0), texture: Path | None = None,
                texture_period: float = 0.3) -> int:
        """A static box that occludes but is no instance; `texture` (a PNG) repeats every
        `texture_period` metres. Textures travel in an OBJ + MTL (the EGL plugin ignores
        textures set with changeVisualShape)."""
        bc = self.bc
        if texture is None:
            vis = bc.createVisualShape(bc.GEOM_BOX, halfExtents=list(half_extents),
                                       rgbaColor=list(rgba))
        else:
            path = textured_box_file(np.asarray(half_extents, float), Path(texture),
                                     texture_period)
            vis = bc.createVisualShape(bc.GEOM_MESH, fileName=str(path), rgbaColor=[1, 1, 1, 1])
        uid = bc.createMultiBody(baseMass=0, baseVisualShapeIndex=vis,
                                 basePosition=list(T_world_box[:3, 3]),
                                 baseOrientation=quat_xyzw_from_R(T_world_box[:3, :3]).tolist())
        self._max_body = max(self._max_body, uid)
        return uid

    def remove(self, uid: int) -> None:
        self.bc.removeBody(uid)

    def set_body_color(self, uid: int, rgba: Sequence[float]) -> None:
        """Colour every link of a body (drops its texture), e.g. a DR distractor."""
        for link in range(-1, self.bc.getNumJoints(uid)):
            self.bc.changeVisualShape(uid, link, rgbaColor=list(rgba), textureUniqueId=-1)

    def set_colors(self, uid: int, colors: Sequence[Any]) -> None:
        """Override part colours (RGB 0..1, one per link), e.g. for part-coloured previews."""
        for i, c in enumerate(colors):
            self.bc.changeVisualShape(uid, i, rgbaColor=[*c, 1.0], textureUniqueId=-1)

    def bodies_for(self, models: Sequence[ObjectModel]) -> list[int]:
        """One body per requested instance, reusing pooled bodies; bodies not requested are
        removed. A parked body would still be drawn in every render (vertex work in every
        pass): measured at 640x480, 5 parked YCB meshes (16k faces) took a 5-object render
        from 30 to 54 ms (TinyRenderer) and 54 to 95 ms (EGL on llvmpipe), a parked tool
        ~2.5 ms, while making a body again costs 4-10 ms."""
        need: dict[str, int] = {}
        for m in models:
            need[m.name] = need.get(m.name, 0) + 1
        for name, pool in self._pool.items():
            for b in pool[need.get(name, 0):]:
                self.remove(b.uid)
            del pool[need.get(name, 0):]
        taken: dict[str, int] = {}
        uids = []
        for m in models:
            pool = self._pool.setdefault(m.name, [])
            k = taken.get(m.name, 0)
            if k == len(pool):
                pool.append(_Body(self._create_body(m), m.name))
            uids.append(pool[k].uid)
            taken[m.name] = k + 1
        return uids

    def set_pose(self, uid: int, T_world_obj: np.ndarray | None) -> None:
        pos: Any = HIDDEN_POSITION
        quat: Any = (0.0, 0.0, 0.0, 1.0)
        if T_world_obj is not None:
            pos, quat = T_world_obj[:3, 3], quat_xyzw_from_R(T_world_obj[:3, :3])
        self.bc.resetBasePositionAndOrientation(uid, list(pos), list(quat))

    # -- rendering ------------------------------------------------------------------------
    def draw_raw(self, cam: Camera, T_cam_world: np.ndarray, light: Light
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One `getCameraImage` of every body: RGBA (H, W, 4) uint8, the z-buffer (H, W)
        float32 in [0, 1] and the segmentation (H, W) int32 (body + ((link + 1) << 24),
        -1 where nothing is drawn), pixel centres at integer coordinates (OpenCV)."""
        return self._raw_render(cam, T_cam_world, light)

    def _raw_render(self, cam: Camera, T_cam_world: np.ndarray, light: Light,
                    capture: list[str] | None = None):
        shift = TINY_SHIFT if self.used == "tiny" else (0.0, 0.0)
        proj = gl_projection(cam.K, cam.width, cam.height, self.near, self.far, shift)
        # The EGL plugin's first image of a client differs from every later one of the same
        # scene (with textured bodies it lacks the shading the plugin sets up while drawing
        # it), so the first is drawn twice: an image must not depend on whether it was a
        # worker's first (worker count, resume).
        repeat = 2 if self.used == "egl" and not self._warm else 1
        self._warm = True
        for _ in range(repeat):
            rgba, zbuf, seg = self._get_image(cam, T_cam_world, light, proj, capture)
        shape = (cam.height, cam.width)  # pybullet hands back numpy arrays: no copies here
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(*shape, 4)
        zbuf = np.asarray(zbuf, dtype=np.float32).reshape(shape)
        seg = np.asarray(seg, dtype=np.int32).reshape(shape)
        return rgba, zbuf, seg

    def _get_image(self, cam: Camera, T_cam_world: np.ndarray, light: Light,
                   proj: np.ndarray, capture: list[str] | None):  # noqa: ANN202
        bc = self.bc
        with quiet_fds(capture):  # the EGL plugin prints a banner when the buffer size changes
            _, _, rgba, zbuf, seg = bc.getCameraImage(
                cam.width, cam.height,
                viewMatrix=to_gl_list(gl_view(T_cam_world)),
                projectionMatrix=to_gl_list(proj),
                lightDirection=list(light.direction), lightColor=list(light.color),
                lightDistance=light.distance, shadow=int(light.shadow),
                lightAmbientCoeff=light.ambient, lightDiffuseCoeff=light.diffuse,
                lightSpecularCoeff=light.specular,
                renderer=bc.ER_BULLET_HARDWARE_OPENGL if self.used == "egl"
                else bc.ER_TINY_RENDERER,
                flags=bc.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
            )
        return rgba, zbuf, seg

    def gain(self, light: Light) -> np.ndarray:
        """Per-channel factor (linear light) this renderer leaves to be applied after
        rendering: intensity, and on EGL the colour as well."""
        g = np.full(3, light.intensity, np.float32)
        if self.used == "egl":
            g *= np.asarray(light.color, np.float32)
        return g

    def _lit(self, rgba: np.ndarray, light: Light) -> np.ndarray:
        """RGB of one render with `gain(light)` applied (exact copy when it is 1)."""
        g = self.gain(light)
        rgb = cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB)  # contiguous; 10x faster than a slice copy
        if np.all(g == 1.0):
            return rgb
        lut = from_linear(TO_LINEAR[:, None] * g[None, :])  # (256, 3): per channel
        return cv2.LUT(rgb, lut.reshape(1, 256, 3), dst=rgb)

    def render(self, cam: Camera, T_cam_world: np.ndarray, uids: Sequence[int],
               light: Light | Sequence[Light] | None = None) -> RenderOutput:
        """Render the current scene; `uids[i]` becomes instance i + 1 in the output.

        Several lights: one render each, summed in linear light (each with its gain); depth
        and labels come from the first (they do not depend on the light)."""
        if light is None or isinstance(light, Light):
            lights = [light or Light()]
        else:
            lights = list(light)
        rgba, zbuf, seg = self._raw_render(cam, T_cam_world, lights[0])
        if len(lights) == 1:
            rgb = self._lit(rgba, lights[0])
        else:
            acc = TO_LINEAR[rgba[..., :3]] * self.gain(lights[0])
            for li in lights[1:]:
                acc += TO_LINEAR[self._raw_render(cam, T_cam_world, li)[0][..., :3]] * \
                    self.gain(li)
            rgb = from_linear(acc)
        drawn = zbuf < 1.0
        depth = zbuffer_to_depth(zbuf, self.near, self.far)
        depth[~drawn] = 0.0
        instance, part = _decode_segmentation(seg, uids, drawn, self._max_body)
        return RenderOutput(rgb, depth, instance, part)

    def render_instances(self, cam: Camera, models: Sequence[ObjectModel],
                         T_cam_objs: Sequence[np.ndarray], light: Light | None = None,
                         amodal: bool = False) -> tuple[RenderOutput, list[RenderOutput]]:
        """Render objects at poses given in the camera frame (the camera is the world).

        Returns the joint render and, with `amodal`, each object rendered alone (amodal
        object and part masks: the BOP `mask/` images); otherwise an empty list.
        """
        uids = self.bodies_for(models)
        for uid, T in zip(uids, T_cam_objs, strict=True):
            self.set_pose(uid, T)
        out = self.render(cam, np.eye(4), uids, light)
        alone: list[RenderOutput] = []
        if amodal:
            for k, uid in enumerate(uids):
                for j, other in enumerate(uids):
                    self.set_pose(other, T_cam_objs[j] if j == k else None)
                alone.append(self.render(cam, np.eye(4), [uid], light))
            for uid, T in zip(uids, T_cam_objs, strict=True):
                self.set_pose(uid, T)
        return out, alone
