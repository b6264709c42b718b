"""The colour image, shaded by ray casting: soft shadows, ambient occlusion, materials and
supersampling, the same with every pybullet backend.

pybullet's EGL plugin honours only a light's direction and bakes a fixed half-ambient,
smooth-box-normal shading into its pixels (no shadows, no albedo pass); TinyRenderer
honours more but is 3-4x slower on rooms. So pybullet draws the labels and depth, and the
colour image is shaded here from the same geometry: a primary ray through every pixel
centre (integer image coordinates, OpenCV, as the labels), materials looked up per hit,
direct light analytic and unshadowed times a denoised visibility per light, and ambient
light times a denoised ambient occlusion (datagen.render.shadows: one shadow ray per pixel;
16 per light and 4 for the occlusion where a pixel is in a penumbra), summed in linear
light; pixels on silhouettes and depth edges are supersampled (`s x s` primary rays,
area-averaged in linear light) before the 8-bit encoding. Back faces are drawn (their
normal turned to the viewer), so open scans are not see-through.

Costs on 2 cores at 640x480 (0.3 M pixels): primary rays ~85 ms, ~50 ms per light and for
the occlusion rays, 16 rays per penumbra pixel (4-12 % of the pixels for a light, 25-60 %
get 4 more occlusion rays), plus shading arithmetic: direct_light takes ~0.4 s of CPU per
PR view of `render`'s defaults (6 views measured).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from datagen.geometry.camera import Camera
from datagen.o3d import load as load_open3d
from datagen.render.lighting import from_linear
from datagen.render.materials import Material
from datagen.render.sampling import surface_edges
from datagen.render.shadows import HitGrid, ShadowRays, direct_light

INVALID = 0xFFFFFFFF  # open3d's geometry id of a ray that hit nothing
_LIN = ((np.arange(256) / 255.0) ** 2.2).astype(np.float32)
@dataclass(frozen=True)
class AreaLight:
    """A spherical light: centre (world, m), radius (m; 0 = hard shadows), colour (linear
    RGB) and intensity (irradiance on a surface facing it at `reference_m`)."""

    position: tuple[float, float, float]
    radius: float = 0.1
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    reference_m: float = 1.5


@dataclass(frozen=True)
class Lighting:
    lights: tuple[AreaLight, ...]
    ambient: tuple[float, float, float] = (0.25, 0.25, 0.25)  # linear, before occlusion
    ao_distance: float = 0.06  # m: occluders nearer than this darken the ambient term
    ao_strength: float = 0.85
    exposure: float = 1.0
    shadows: bool = True  # False: no shadow or occlusion rays (lights reach everything)


def kelvin_rgb(kelvin: float) -> tuple[float, float, float]:
    """Linear RGB of a black body at `kelvin` (2000-12000 K), normalised to max 1
    (Tanner Helland's fit of the CIE tables, in display values, then linearised)."""
    t = float(np.clip(kelvin, 1000, 40000)) / 100.0
    r = 255.0 if t <= 66 else 329.699 * (t - 60) ** -0.1332
    g = 99.4708 * np.log(t) - 161.1196 if t <= 66 else 288.122 * (t - 60) ** -0.0755
    b = 255.0 if t >= 66 else (0.0 if t <= 19 else 138.518 * np.log(t - 10) - 305.045)
    rgb = np.clip(np.array([r, g, b]) / 255.0, 0, 1) ** 2.2
    rgb = rgb / rgb.max()
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]))


@dataclass
class Shaded:
    """One shaded view. Pixel (v, u) = row v, column u."""

    rgb: np.ndarray  # (H, W, 3) uint8
    coverage: np.ndarray  # (H, W) float32: share of a pixel's samples that hit a surface
    depth: np.ndarray  # (H, W) float32: exact z-depth (m) at the pixel centre, 0 = nothing
    tag: np.ndarray  # (H, W) uint8 (int32 past 254): the tag of the surface at the centre
    part: np.ndarray  # (H, W) same type: the part tag of the surface at the centre
    albedo: np.ndarray  # (H, W) float32: linear luminance of the base colour there
    specular: np.ndarray  # (H, W) float32: the material's specular level there


@dataclass
class _Geometry:
    material: Material
    tag: int  # the caller's label of the surface (render: instance index + 1, 0 = other)
    part: int  # and of its part (render: part index + 1, 0 = none)
    R_local_world: np.ndarray  # (3, 3)
    t_local_world: np.ndarray  # (3,)
    faces: np.ndarray | None = None  # (F, 3) for smooth normals / uv
    vertex_normals: np.ndarray | None = None  # (V, 3) world
    uv: np.ndarray | None = None  # (V, 2)


@dataclass
class ShadeScene:
    """Geometry for shading one scene (world frame). Not thread-safe."""

    threads: int = 0
    _geoms: list[_Geometry] = field(default_factory=list)
    _scene: object = None

    def __post_init__(self) -> None:
        o3d = load_open3d()

        self._o3d = o3d
        self._scene = o3d.t.geometry.RaycastingScene(nthreads=self.threads)

    def add(self, vertices: np.ndarray, faces: np.ndarray, T_world_local: np.ndarray,
            material: Material, uv: np.ndarray | None = None,
            vertex_normals: np.ndarray | None = None, tag: int = 0, part: int = 0) -> int:
        """Add a triangle mesh given in its local frame (m); `vertex_normals` (local) give
        smooth shading, else faces are flat; `uv` per vertex for `mapping="uv"`."""
        o3d = self._o3d
        R, t = T_world_local[:3, :3], T_world_local[:3, 3]
        vw = (np.asarray(vertices, np.float64) @ R.T + t).astype(np.float32)
        gid = self._scene.add_triangles(o3d.core.Tensor(vw),  # type: ignore[attr-defined]
                                        o3d.core.Tensor(np.asarray(faces, np.uint32)))
        assert gid == len(self._geoms)
        need = vertex_normals is not None or uv is not None
        self._geoms.append(_Geometry(
            material, tag, part, R.T.astype(np.float32), (-R.T @ t).astype(np.float32),
            np.asarray(faces, np.int64) if need else None,
            None if vertex_normals is None else (np.asarray(vertex_normals) @ R.T)
            .astype(np.float32),
            None if uv is None else np.asarray(uv, np.float32)))
        return gid

    def occluded(self, rays: np.ndarray, tfar: float) -> np.ndarray:
        """(N,) whether the segment origin + t * dir, 0 < t < tfar, of each ray (N, 6)
        float32 (origin, direction) meets a surface."""
        return self._scene.test_occlusions(  # type: ignore[attr-defined]
            self._o3d.core.Tensor(rays), tnear=0.0, tfar=float(tfar)).numpy().view(bool)

    def _cast(self, cam: Camera, T_cam_world: np.ndarray, u: np.ndarray, v: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, dict]:
        """Rays through image points (u, v) (pixel centres at integers): (origin (3,),
        directions (N, 3) with z = 1 in the camera frame, open3d's answers as numpy)."""
        o3d = self._o3d
        R_wc = T_cam_world[:3, :3].T
        origin = (-R_wc @ T_cam_world[:3, 3]).astype(np.float32)
        d = np.empty((len(u), 3), np.float32)
        d[:, 0] = (u - cam.K[0, 2]) / cam.K[0, 0]
        d[:, 1] = (v - cam.K[1, 2]) / cam.K[1, 1]
        d[:, 2] = 1.0
        d = d @ R_wc.T.astype(np.float32)
        rays = np.concatenate([np.broadcast_to(origin, d.shape), d], 1)
        ans = self._scene.cast_rays(o3d.core.Tensor(rays))  # type: ignore[attr-defined]
        return origin, d, {k: ans[k].numpy() for k in ("t_hit", "geometry_ids",
                                                        "primitive_ids", "primitive_uvs",
                                                        "primitive_normals")}

    def tag_share(self, cam: Camera, T_cam_world: np.ndarray, step: int = 8) -> float:
        """The share of the image whose surface carries a tag (> 0), from rays through
        every `step`-th pixel centre along each axis."""
        u, v = np.meshgrid(np.arange(step // 2, cam.width, step, dtype=np.float32),
                           np.arange(step // 2, cam.height, step, dtype=np.float32))
        gid = self._cast(cam, T_cam_world, u.ravel(), v.ravel())[2]["geometry_ids"]
        tags = np.array([g.tag for g in self._geoms] + [0])
        return float((tags[np.where(gid == INVALID, len(self._geoms), gid)] > 0).mean())

    def first_hit(self, origin: np.ndarray, target: np.ndarray) -> tuple[float, int]:
        """Along the ray from `origin` towards `target` (world): the distance to the first
        surface (inf: none) and its tag."""
        d = np.asarray(target, np.float64) - origin
        rays = np.concatenate([origin, d / np.linalg.norm(d)]).astype(np.float32)[None]
        ans = self._scene.cast_rays(self._o3d.core.Tensor(rays))  # type: ignore[attr-defined]
        gid = int(ans["geometry_ids"].numpy()[0])
        if gid == INVALID:
            return float("inf"), 0
        return float(ans["t_hit"].numpy()[0]), self._geoms[gid].tag

    def render(self, cam: Camera, T_cam_world: np.ndarray, lighting: Lighting,
               rng: np.random.Generator, supersample: int = 2,
               background: np.ndarray | None = None,
               shadow_rays: ShadowRays = ShadowRays()) -> Shaded:
        """The colour image and what the pixel centres hit (`Shaded`). `background`
        (H, W, 3) uint8 shows where no surface is hit; `shadow_rays` how shadows and
        occlusion are sampled (datagen.render.shadows).

        Every pixel is shaded at its centre; pixels on a silhouette or depth edge are
        supersampled (`supersample` x `supersample` samples, colour area-averaged in linear
        light), each sample lit as the nearest pixel centre on the same surface."""
        w, h = cam.width, cam.height
        vv, uu = np.divmod(np.arange(w * h), w)
        origin, d, ans = self._cast(cam, T_cam_world, uu.astype(np.float32),
                                    vv.astype(np.float32))
        gid = ans["geometry_ids"]
        hit = np.flatnonzero(gid != INVALID)
        bg = np.zeros((w * h, 3), np.float32) if background is None else \
            _LIN[background.reshape(-1, 3)]
        lin = bg.copy()
        lum = np.zeros(w * h, np.float32)
        specular = np.zeros(w * h, np.float32)
        D = np.zeros((w * h, 3), np.float32)  # diffuse irradiance (times albedo: colour)
        S = np.zeros((w * h, 3), np.float32)  # specular
        if hit.size:
            alb, surf = self._surface(hit, ans, d, origin, pixel_width(cam))
            lum[hit] = alb @ np.array([0.2126, 0.7152, 0.0722], np.float32)
            specular[hit] = surf["spec"]
            t = np.zeros(w * h, np.float32)
            t[hit] = ans["t_hit"][hit]
            grid = HitGrid((h, w), hit, gid.reshape(h, w), t.reshape(h, w))
            D[hit], S[hit] = direct_light(self.occluded, surf, lighting, grid, rng,
                                          shadow_rays)
            D *= lighting.exposure  # the surfaces' exposure (a background photo is exposed)
            S *= lighting.exposure
            lin[hit] = alb * D[hit] + S[hit]
        cover = np.zeros(w * h, np.float32)
        cover[hit] = 1.0
        s = int(supersample)
        if s > 1:
            edge = np.flatnonzero(surface_edges(gid.reshape(h, w), ans["t_hit"].reshape(h, w)))
            if edge.size:
                lin[edge], cover[edge] = self._supersample(cam, T_cam_world, edge, s, gid, D,
                                                           S, bg)
        out = from_linear(lin.reshape(h, w, 3))
        depth = np.zeros(w * h, np.float32)
        depth[hit] = ans["t_hit"][hit]  # rays (x, y, 1) in the camera frame: z-depth
        small = max([g.tag for g in self._geoms] + [g.part for g in self._geoms] + [0]) < 255
        dtype = np.uint8 if small else np.int32
        tags = np.array([g.tag for g in self._geoms] + [0], dtype)
        parts = np.array([g.part for g in self._geoms] + [0], dtype)
        row = np.where(gid == INVALID, len(self._geoms), gid)
        return Shaded(out, cover.reshape(h, w), depth.reshape(h, w),
                      tags[row].reshape(h, w), parts[row].reshape(h, w), lum.reshape(h, w),
                      specular.reshape(h, w))

    def _supersample(self, cam: Camera, T_cam_world: np.ndarray, edge: np.ndarray, s: int,
                     gid: np.ndarray, D: np.ndarray, S: np.ndarray, bg: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Mean linear colour and coverage of s x s samples in each `edge` pixel."""
        w, h = cam.width, cam.height
        off = (np.arange(s, dtype=np.float32) + 0.5) / s - 0.5
        ou, ov = np.meshgrid(off, off)
        pv, pu = np.divmod(edge, w)
        u = (pu[:, None] + ou.reshape(1, -1)).reshape(-1)
        v = (pv[:, None] + ov.reshape(1, -1)).reshape(-1)
        origin, d, ans = self._cast(cam, T_cam_world, u, v)
        sg = ans["geometry_ids"]
        pix = np.repeat(edge, s * s)
        col = bg[pix].copy()
        hit = np.flatnonzero(sg != INVALID)
        if hit.size:
            alb, _ = self._surface(hit, ans, d, origin, pixel_width(cam) / s)
            # light a sample as the nearest pixel centre (3 x 3) that saw the same surface
            src = pix[hit].copy()
            found = gid[src] == sg[hit]
            for dy, dx in ((0, -1), (0, 1), (-1, 0), (1, 0), (-1, -1), (-1, 1), (1, -1),
                           (1, 1)):
                todo = np.flatnonzero(~found)
                if todo.size == 0:
                    break
                y = np.clip(pix[hit[todo]] // w + dy, 0, h - 1)
                x = np.clip(pix[hit[todo]] % w + dx, 0, w - 1)
                nb = y * w + x
                ok = gid[nb] == sg[hit[todo]]
                src[todo[ok]] = nb[ok]
                found[todo[ok]] = True
            col[hit] = alb * D[src] + S[src]
        cov = np.zeros(len(pix), np.float32)
        cov[hit] = 1.0
        n = s * s
        return col.reshape(-1, n, 3).mean(1), cov.reshape(-1, n).mean(1)

    def _surface(self, hit: np.ndarray, ans: dict, d: np.ndarray, origin: np.ndarray,
                 pixel: float) -> tuple[np.ndarray, dict]:
        """(albedo (N, 3) linear, the hits' geometry: points, normals turned to the viewer,
        unit view vectors, roughness, specular). `pixel`: a sample's width on the image
        plane at depth 1 (1 / focal length in pixels, over the supersampling): the
        albedo is filtered to the sample's footprint on the surface."""
        sel_all: np.ndarray | slice = slice(None) if len(hit) == len(d) else hit  # no gathers
        t = ans["t_hit"][sel_all]
        gid = ans["geometry_ids"][sel_all]
        prim = ans["primitive_ids"][sel_all].astype(np.int64)
        bary = ans["primitive_uvs"][sel_all]
        n = ans["primitive_normals"][sel_all]
        dh = d[sel_all]
        p = origin + dh * t[:, None]
        length = np.sqrt(np.einsum("ij,ij->i", dh, dh))  # |d|
        view = -dh / length[:, None]
        n = np.where((np.einsum("ij,ij->i", n, view) < 0)[:, None], -n, n)  # double-sided
        # the footprint's width: the sample's solid angle pixel^2 / |d|^3 (d has z = 1)
        # times the squared distance (t |d|)^2 (t is the depth), over cos, square-rooted
        cos = np.maximum(np.einsum("ij,ij->i", n, view), np.float32(0.05))
        foot = t * np.float32(pixel) / np.sqrt(length * cos)
        albedo = np.empty((len(hit), 3), np.float32)
        rough = np.empty(len(hit), np.float32)
        spec = np.empty(len(hit), np.float32)
        order = np.argsort(gid, kind="stable")
        bounds = np.flatnonzero(np.diff(gid[order])) + 1
        for sel in np.split(order, bounds):
            geo = self._geoms[int(gid[sel[0]])]
            wts = None
            if geo.faces is not None:
                f = geo.faces[prim[sel]]
                b = bary[sel]
                wts = np.stack([1 - b[:, 0] - b[:, 1], b[:, 0], b[:, 1]], 1).astype(np.float32)
            if geo.vertex_normals is not None and wts is not None:
                ns = np.einsum("nk,nkc->nc", wts, geo.vertex_normals[f])
                ns /= np.maximum(np.sqrt(np.einsum("ij,ij->i", ns, ns)), 1e-9)[:, None]
                ns = np.where((np.einsum("ij,ij->i", ns, n[sel]) < 0)[:, None], -ns, ns)
                n[sel] = ns
            uv = None
            if geo.uv is not None and wts is not None:
                uv = np.einsum("nk,nkc->nc", wts, geo.uv[f])
            local = p[sel] @ geo.R_local_world.T + geo.t_local_world
            albedo[sel] = geo.material.albedo(local, n[sel] @ geo.R_local_world.T, uv,
                                              foot[sel])
            rough[sel] = geo.material.roughness
            spec[sel] = geo.material.specular
        return albedo, {"p": p, "n": n, "view": view, "t": t, "rough": rough, "spec": spec}


def pixel_width(cam: Camera) -> float:
    """A pixel's width on the image plane at depth 1 (1 / the focal length in pixels,
    their geometric mean over x and y)."""
    return 1.0 / float(np.sqrt(cam.K[0, 0] * cam.K[1, 1]))


def box_mesh(half: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (8, 3), faces (12, 3)) of an axis-aligned box centred at the origin,
    faces wound outwards."""
    import trimesh

    b = trimesh.creation.box(extents=2 * np.asarray(half, float))
    return np.asarray(b.vertices), np.asarray(b.faces)
