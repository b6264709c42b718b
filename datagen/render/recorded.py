"""One recorded scene, three drawers: the record of what was added to the ray-cast scene,
which the other colour drawers (Blender's Cycles, pybullet) rebuild as it is.

`RecordedScene` is a `ShadeScene` that also keeps each `add` call (a mesh in its local
frame, its pose, material, texture coordinates, normals and tags) as a `Surface`. The ray
caster keeps giving the labels, depth and camera placement of the very same scene, so a
drawer changes the colour image and nothing else. A drawer (`Drawer`) turns the record and
one view (camera, lights, optional background) into a `Drawn` image: its colour and the
tag of the surface it drew at each pixel, checked against the ray cast's tags away from
edges (`index_agreement`).

Also here, because both drawers need it: `box_axes`, the per-corner metric coordinates of a
box-mapped material (`materials.Material.albedo`'s mapping), and Cycles' UVs from them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from datagen.geometry.camera import Camera
from datagen.render.materials import Material
from datagen.render.shading import INVALID, Lighting, Shaded, ShadeScene, pixel_width

_LUMINANCE = np.array([0.2126, 0.7152, 0.0722], np.float32)


@dataclass(frozen=True)
class Surface:
    """One `ShadeScene.add` call, as a drawer rebuilds it (local frame, metres)."""

    vertices: np.ndarray
    faces: np.ndarray
    T_world_local: np.ndarray
    material: Material
    uv: np.ndarray | None
    vertex_normals: np.ndarray | None
    tag: int
    part: int


@dataclass
class RecordedScene(ShadeScene):
    """A ShadeScene that also keeps its surfaces for another drawer."""

    surfaces: list[Surface] = field(default_factory=list)
    _dirs: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32), repr=False)
    _dirs_key: tuple = field(default=(), repr=False)  # the camera `_dirs` are of

    def add(self, vertices: np.ndarray, faces: np.ndarray, T_world_local: np.ndarray,
            material: Material, uv: np.ndarray | None = None,
            vertex_normals: np.ndarray | None = None, tag: int = 0, part: int = 0) -> int:
        gid = super().add(vertices, faces, T_world_local, material, uv, vertex_normals, tag,
                          part)
        self.surfaces.append(Surface(np.asarray(vertices), np.asarray(faces),
                                     np.asarray(T_world_local, np.float64), material,
                                     None if uv is None else np.asarray(uv), vertex_normals,
                                     tag, part))
        return gid

    def labels(self, cam: Camera, T_cam_world: np.ndarray, surface: bool = True) -> Shaded:
        """`render`'s answer without its colour (the image is black, coverage 0 or 1): the
        z-depth, tags and parts at the pixel centres and, with `surface`, the albedo and
        specular level there (for a depth sensor model; zeros without), from the rays
        through the pixel centres alone, no light: all the labels need when another drawer
        draws the colour. Equal to `render`'s fields (tested)."""
        w, h = cam.width, cam.height
        if surface:
            vv, uu = np.divmod(np.arange(w * h), w)
            origin, d, ans = self._cast(cam, T_cam_world, uu.astype(np.float32),
                                        vv.astype(np.float32))
        else:
            ans = self._centre_rays(cam, T_cam_world)
        gid = ans["geometry_ids"]
        hit = np.flatnonzero(gid != INVALID)
        lum = np.zeros(w * h, np.float32)
        specular = np.zeros(w * h, np.float32)
        if surface and hit.size:
            alb, surf = self._surface(hit, ans, d, origin, pixel_width(cam))
            lum[hit] = alb @ _LUMINANCE
            specular[hit] = surf["spec"]
        depth = np.zeros(w * h, np.float32)
        depth[hit] = ans["t_hit"][hit]  # rays (x, y, 1) in the camera frame: z-depth
        geoms = self._geoms
        small = max([g.tag for g in geoms] + [g.part for g in geoms] + [0]) < 255
        dtype = np.uint8 if small else np.int32
        row = np.where(gid == INVALID, len(geoms), gid)
        tags = np.array([g.tag for g in geoms] + [0], dtype)[row]
        parts = np.array([g.part for g in geoms] + [0], dtype)[row]
        cover = (gid != INVALID).astype(np.float32)
        return Shaded(np.zeros((h, w, 3), np.uint8), cover.reshape(h, w), depth.reshape(h, w),
                      tags.reshape(h, w), parts.reshape(h, w), lum.reshape(h, w),
                      specular.reshape(h, w))

    def _centre_rays(self, cam: Camera, T_cam_world: np.ndarray) -> dict[str, np.ndarray]:
        """t_hit and geometry_ids of the rays through every pixel centre, the very rays of
        `ShadeScene._cast` (the same float32 arithmetic, so the same hits), with their
        camera-frame directions kept per camera: a third of the cost of a `_cast`."""
        key = (cam.K.tobytes(), cam.width, cam.height)
        if self._dirs_key != key:
            w, h = cam.width, cam.height
            vv, uu = np.divmod(np.arange(w * h), w)
            d = np.empty((w * h, 3), np.float32)
            d[:, 0] = (uu.astype(np.float32) - cam.K[0, 2]) / cam.K[0, 0]
            d[:, 1] = (vv.astype(np.float32) - cam.K[1, 2]) / cam.K[1, 1]
            d[:, 2] = 1.0
            self._dirs, self._dirs_key = d, key
        R_wc = T_cam_world[:3, :3].T
        rays = np.empty((len(self._dirs), 6), np.float32)
        rays[:, :3] = (-R_wc @ T_cam_world[:3, 3]).astype(np.float32)
        rays[:, 3:] = self._dirs @ R_wc.T.astype(np.float32)
        ans = self._scene.cast_rays(self._o3d.core.Tensor(rays))  # type: ignore[attr-defined]
        return {k: ans[k].numpy() for k in ("t_hit", "geometry_ids")}


@dataclass
class Drawn:
    """One drawn view: its colour image and what the drawer saw at each pixel."""

    rgb: np.ndarray  # (H, W, 3) uint8
    object_index: np.ndarray  # (H, W) int: tag of the surface drawn there (0: none/untagged)


class Drawer(Protocol):
    """A colour drawer of recorded scenes (one per worker process)."""

    name: str  # "cycles", "pybullet": names the agreement check in the records

    def draw(self, scene: RecordedScene, cam: Camera, T_cam_world: np.ndarray,
             lighting: Lighting, seed: int, background: np.ndarray | None = None) -> Drawn:
        """The colour image of `scene` seen from T_cam_world (OpenCV camera frame);
        `background` (H, W, 3) uint8 where no surface is; `seed` for any randomness."""
        ...

    def close(self) -> None: ...


def box_axes(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per corner (3F,): the two local coordinates (metres) of `materials.Material.albedo`'s
    box mapping, the axes across the dominant axis of each face's normal."""
    tri = vertices[faces]  # (F, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    dom = np.repeat(np.argmax(np.abs(n), axis=1), 3)
    p = tri.reshape(-1, 3)
    return np.where(dom == 0, p[:, 1], p[:, 0]), np.where(dom == 2, p[:, 1], p[:, 2])


def box_uv(vertices: np.ndarray, faces: np.ndarray, material: Material) -> np.ndarray:
    """Per-corner UVs (3F, 2) of a box-mapped material: `box_axes` at `px_per_m`, the
    image centred; OBJ's convention (v up the image). Beyond [0, 1] the material mirrors
    the image."""
    assert material.image is not None
    h, w = material.image.shape[:2]
    a, b = box_axes(vertices, faces)
    x = a * material.px_per_m + w / 2  # image pixel coordinates (centres at integers)
    y = b * material.px_per_m + h / 2
    return np.stack([(x + 0.5) / w, 1.0 - (y + 0.5) / h], 1)


def edge_band(labels: np.ndarray, px: int = 1) -> np.ndarray:
    """(H, W) bool: pixels within `px` pixels (8-neighbourhood) of a change of label."""
    h, w = labels.shape
    pad = np.pad(labels, px, mode="edge")
    near = np.zeros((h, w), bool)
    for dy in range(-px, px + 1):
        for dx in range(-px, px + 1):
            near |= pad[px + dy:px + dy + h, px + dx:px + dx + w] != labels
    return near


def index_agreement(object_index: np.ndarray, tags: np.ndarray,
                    ignore: Sequence[int] = ()) -> float:
    """Share of pixels, away from 1 px of any edge of `tags`, where a drawer's object index
    equals the ray cast's tag (instance index + 1, 0 = unlabelled)."""
    away = ~edge_band(np.asarray(tags, np.int64))
    t = np.asarray(tags, np.int64)
    for i in ignore:
        away &= t != i
    if not away.any():
        return 1.0
    return float((object_index[away] == t[away]).mean())
