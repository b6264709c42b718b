"""Direct and ambient light of the ray-cast shading, with clean soft shadows.

Per light, the irradiance from the light's centre is analytic (exact for a sphere above the
horizon) and multiplied by a visibility in [0, 1]; the ambient term by an occlusion factor.
Both come from rays, adaptively:

1. one shadow ray per pixel (its light point from 16 strata of the light's disc, the
   stratum dithered over each 4 x 4 block of pixels, turned at random per pixel), and one
   cosine-distributed occlusion ray;
2. a pixel within r px of one whose (2r + 1)^2 neighbourhood saw both outcomes is in a
   penumbra (or where occlusion varies): it casts `ShadowRays.penumbra` rays per light,
   spread over all 16 strata of the disc (a Vogel spiral turned per pixel), and
   `ShadowRays.occlusion` occlusion rays over as many bands of the hemisphere;
3. the visibility of penumbra pixels (and of those within `smooth` px of them) is averaged
   over the (2 smooth + 1)^2 same-surface neighbourhood (geometry id, depth within 2 %), so
   what is left of the sampling noise is well below one grey level (bench/shadows.py: 0.30
   RMS, from 1.14 with one ray per pixel) while shadow edges stay where the surfaces are.

Pixels away from a penumbra keep their one exact ray (fully lit or fully shadowed), so the
cost is one ray per pixel and light, 15 more in a penumbra of that light (the first ray is
reused) and 3 more occlusion rays where occlusion varies. Over `render`'s PR views (3 scenes
x 4 views, seed 2) a light's penumbra covers 3-98 % of the hits (median 46 %: the key light
is up to 25 cm wide) and occlusion varies in 27-51 % (median 35 %): 1.8 M occlusion rays a
640 x 480 view. The penumbra test looks at 3 x 3 neighbourhoods (`radius` 1): 5 x 5 cast 26 %
more rays for the same residual noise (bench/shadows.py: 0.29 against 0.30 grey levels).

Highlights: the specular lobe of a pixel is widened by how much the surface normal turns
within its 3 x 3 neighbourhood on the same smooth surface (Toksvig's factor; creases
between flat faces do not count), so a glossy curved surface
sampled once per pixel shows a highlight, not single white pixels; and it is multiplied by
the same denoised visibility as the diffuse term.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from datagen.render.sampling import (
    BAYER4,
    SPHERE,
    STRATA,
    TURNS,
    disc_table,
    smooth_same_surface,
)

#: occluded(rays (N, 6) float32: origin, direction; tfar) -> (N,) bool: whether the segment
#: origin + t * direction, 0 < t < tfar, meets a surface
Occluded = Callable[[np.ndarray, float], np.ndarray]


@dataclass(frozen=True)
class ShadowRays:
    """How shadows and ambient occlusion are sampled (see the module docstring)."""

    penumbra: int = 16  # shadow rays per light in a penumbra pixel (1..STRATA * TURNS)
    occlusion: int = 4  # ambient-occlusion rays where occlusion varies
    radius: int = 1  # px: a pixel is in a penumbra when this neighbourhood's rays disagree
    smooth: int = 3  # px: same-surface averaging radius of penumbra visibility


@dataclass
class HitGrid:
    """The image of primary hits: `shape` (H, W), `hit` (N,) flat indices of the pixels that
    hit a surface, `gid` (H, W) their geometry ids and `t` (H, W) their distances (0 where
    nothing is hit)."""

    shape: tuple[int, int]
    hit: np.ndarray
    gid: np.ndarray
    t: np.ndarray

    def image(self, values: np.ndarray, fill: float = 0.0) -> np.ndarray:
        """(H, W, ...) float32 image of per-hit `values` (N, ...), `fill` elsewhere."""
        h, w = self.shape
        img = np.full((h * w,) + values.shape[1:], fill, np.float32)
        img[self.hit] = values
        return img.reshape((h, w) + values.shape[1:])

    def mixed(self, values: np.ndarray, r: int) -> np.ndarray:
        """(N,) bool: hits whose (2r + 1)^2 neighbourhood of hits holds values that differ
        (any surface: a shadow edge running onto another surface counts)."""
        k = np.ones((2 * r + 1, 2 * r + 1), np.uint8)
        hi = cv2.dilate(self.image(values, 0.0), k).reshape(-1)[self.hit]
        lo = cv2.erode(self.image(values, 1.0), k).reshape(-1)[self.hit]
        return hi > lo

    def near(self, sel: np.ndarray, r: int) -> np.ndarray:
        """(N,) bool: hits within r pixels (a (2r + 1)^2 square) of a hit in `sel` (N,)."""
        k = np.ones((2 * r + 1, 2 * r + 1), np.uint8)
        return cv2.dilate(self.image(sel.astype(np.float32)), k).reshape(-1)[self.hit] > 0

    def smooth(self, values: np.ndarray, r: int) -> np.ndarray:
        """(N, ...) mean of `values` over the (2r + 1)^2 same-surface neighbourhood."""
        img = self.image(values)
        if img.ndim == 2:
            img = img[..., None]
        out = smooth_same_surface(img, self.gid, self.t, r).reshape(-1, img.shape[-1])
        return out[self.hit].reshape(values.shape)


def _strata(grid: HitGrid, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(stratum (N,) int in [0, STRATA), turn (N,) int in [0, TURNS)) of each hit's first ray:
    the 16 strata dithered over every 4 x 4 block of pixels, the turn at random."""
    vv, uu = np.divmod(grid.hit, grid.shape[1])
    strat = (BAYER4[vv % 4, uu % 4] + rng.random(len(grid.hit), dtype=np.float32)) / 16
    k = np.minimum((strat * STRATA).astype(np.int32), STRATA - 1)
    j = np.minimum((rng.random(len(grid.hit), dtype=np.float32) * TURNS).astype(np.int32),
                   TURNS - 1)
    return k, j


def _rows(k: np.ndarray, j: np.ndarray, m: int) -> np.ndarray:
    """(N, m) sample-table rows: m strata spread over all STRATA (the pixel's own first), each
    pixel's turn `j`."""
    spread = (np.arange(m) * STRATA) // m
    kk = (k[:, None] + spread[None, :]) % STRATA
    return kk * TURNS + j[:, None]


def _visibility(occluded: Occluded, origin: np.ndarray, p: np.ndarray, lit: np.ndarray,
                centre: np.ndarray, disc: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(len(lit),) share of the rays from hits `lit` (their ray origins `origin`, just off
    the surface points `p`) to disc points `rows` (len(lit), m) that reach the light
    (nothing is inside a light: segments end just before its points)."""
    m = rows.shape[1]
    rays = np.empty((len(lit), m, 6), np.float32)
    rays[:, :, :3] = origin[lit][:, None]
    np.add(disc[rows], (centre - p[lit])[:, None], out=rays[:, :, 3:])
    occ = occluded(rays.reshape(-1, 6), 0.9999).reshape(-1, m)
    return occ.sum(1, dtype=np.float32)  # rays that did NOT reach: callers take 1 - share


def _light_visibility(occluded: Occluded, surf: dict, centre: np.ndarray, radius: float,
                      lit: np.ndarray, grid: HitGrid, k: np.ndarray, j: np.ndarray,
                      rays: ShadowRays) -> np.ndarray:
    """(N,) denoised visibility of a spherical light from every hit (0 where unlit)."""
    p, n, t = surf["p"], surf["n"], surf["t"]
    origin = p + n * (2e-4 + 2e-4 * t)[:, None]
    middle = p[::97].mean(0)  # where the scene is, seen from the light: its disc faces it
    disc = disc_table(centre - middle) * np.float32(radius)
    first = np.zeros(len(p), np.float32)  # the first ray of each lit hit: 1 blocked, 0 not
    first[lit] = _visibility(occluded, origin, p, lit, centre, disc,
                             (k[lit] * TURNS + j[lit])[:, None])
    vis = np.zeros(len(p), np.float32)
    vis[lit] = 1.0 - first[lit]
    if radius <= 0 or rays.penumbra <= 1:
        return vis
    lit_mask = np.zeros(len(p), bool)
    lit_mask[lit] = True
    mixed = grid.mixed(vis, rays.radius)
    if not mixed.any():
        return vis
    # the pixels near disagreeing rays: a lone pixel whose neighbours all agreed by chance
    # would keep its one ray among sampled ones (a speck)
    pen = np.flatnonzero(grid.near(mixed, rays.radius) & lit_mask)
    m = min(rays.penumbra, STRATA * TURNS)
    # the first of a penumbra pixel's m rays is the one already cast: the other m - 1 only
    blocked = first[pen] + _visibility(occluded, origin, p, pen, centre, disc,
                                       _rows(k[pen], j[pen], m)[:, 1:])
    vis[pen] = 1.0 - blocked / np.float32(m)
    soft = grid.near(mixed, rays.radius + rays.smooth)
    vis[soft] = grid.smooth(vis, rays.smooth)[soft]
    return vis


def _occlusion(occluded: Occluded, surf: dict, ambient_strength: float, distance: float,
               grid: HitGrid, k: np.ndarray, j: np.ndarray, rays: ShadowRays) -> np.ndarray:
    """(N,) 1 - strength * (share of cosine-distributed rays meeting a surface within
    `distance`), adaptive and denoised as the shadows."""
    p, n = surf["p"], surf["n"]

    origin = p + n * np.float32(3e-4)

    def blocked(idx: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """(len(idx),) how many of the rays `rows` (len(idx), m) from hits `idx` meet a
        surface within `distance`."""
        m = rows.shape[1]
        rays = np.empty((len(idx), m, 6), np.float32)
        ni = n[idx][:, None]
        rays[:, :, :3] = origin[idx][:, None]
        d = rays[:, :, 3:]
        np.add(SPHERE[rows], ni, out=d)  # n + a uniform point of the sphere: cosine about n
        d /= np.maximum(np.sqrt(np.einsum("ijk,ijk->ij", d, d)), 1e-6)[..., None]
        return occluded(rays.reshape(-1, 6), distance).reshape(-1, m).sum(
            1, dtype=np.float32)

    every = np.arange(len(p))
    # the hemisphere's strata in reverse of the lights' (its bands and the disc's radii
    # would otherwise line up in every pixel)
    kk = STRATA - 1 - k
    first = blocked(every, (kk * TURNS + j)[:, None])
    occ = first.copy()
    if rays.occlusion > 1:
        mixed = grid.mixed(occ, rays.radius)
        if mixed.any():
            var = np.flatnonzero(grid.near(mixed, rays.radius))
            m = min(rays.occlusion, STRATA * TURNS)
            # the first of the m rays is the one already cast: the other m - 1 only
            occ[var] = (first[var] + blocked(var, _rows(kk[var], j[var], m)[:, 1:])
                        ) / np.float32(m)
            soft = grid.near(mixed, rays.radius + rays.smooth)
            occ[soft] = grid.smooth(occ, rays.smooth)[soft]
    return (1.0 - ambient_strength * occ).astype(np.float32)


def _toksvig(n: np.ndarray, grid: HitGrid) -> np.ndarray:
    """(N,) length of the mean unit normal over each hit's 3 x 3 neighbourhood on the same
    smooth surface (geometry id, depth within 2 %, normals within 37 degrees: a crease
    between flat faces is an edge, not a curve): 1 where flat, less where the surface
    curves within a pixel's reach."""
    h, w = grid.shape
    img = grid.image(n)
    gid, t = grid.gid, grid.t
    acc = img.copy()
    cnt = np.ones((h, w), np.float32)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy == dx == 0:
                continue
            a = (slice(max(0, -dy), h - max(0, dy)), slice(max(0, -dx), w - max(0, dx)))
            b = (slice(max(0, dy), h - max(0, -dy)), slice(max(0, dx), w - max(0, -dx)))
            nb = img[b]
            ok = (gid[a] == gid[b]) & (np.abs(t[a] - t[b]) <= 0.02 * t[a]) & \
                (np.einsum("ijk,ijk->ij", img[a], nb) > 0.8)
            acc[a] += nb * ok[..., None]
            cnt[a] += ok
    m = (acc / cnt[..., None]).reshape(-1, 3)[grid.hit]
    return np.clip(np.sqrt(np.einsum("ij,ij->i", m, m)), 1e-3, 1.0)


def direct_light(occluded: Occluded, surf: dict, lighting, grid: HitGrid,  # noqa: ANN001
                 rng: np.random.Generator, rays: ShadowRays = ShadowRays()
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(diffuse irradiance D, specular S) of the hits, both (N, 3) linear, colour = albedo *
    D + S. `surf`: the hits' points p, normals n (turned to the viewer), unit view vectors,
    distances t, roughness, specular (ShadeScene._surface); `lighting` a shading.Lighting;
    `grid` the hits' image; draws from `rng` in a fixed order (deterministic)."""
    p, n, view = surf["p"], surf["n"], surf["view"]
    k, j = _strata(grid, rng)
    shadows = bool(lighting.shadows)
    D = np.empty((len(p), 3), np.float32)
    D[:] = np.asarray(lighting.ambient, np.float32)
    if shadows and lighting.ao_strength > 0 and lighting.ao_distance > 0:
        D *= _occlusion(occluded, surf, float(lighting.ao_strength),
                        float(lighting.ao_distance), grid, k, j, rays)[:, None]
    S = np.zeros_like(D)
    spec = surf["spec"]
    glossy = bool((spec >= 0.03).any())  # paint, paper and cloth: no highlight worth it
    if glossy:
        shin = 2.0 / np.maximum(surf["rough"], 0.05) ** 4 - 2.0
        na = _toksvig(n, grid)
        shin = na * shin / (na + shin * (1.0 - na))  # Toksvig: the lobe the pixel sees
    for i, li in enumerate(lighting.lights):
        centre = np.asarray(li.position, np.float32)
        L = centre - p
        inv = 1.0 / np.maximum(np.sqrt(np.einsum("ij,ij->i", L, L)), 1e-9)
        ndl = np.maximum(np.einsum("ij,ij->i", n, L) * inv, 0.0)
        if shadows:
            # light i turns every pixel's points by i times the golden angle's share
            ji = (j + int(round(0.381966 * i * TURNS))) % TURNS
            ndl = ndl * _light_visibility(occluded, surf, centre, float(li.radius),
                                          np.flatnonzero(ndl > 0), grid, k, ji, rays)
        w = ndl * np.minimum((np.float32(li.reference_m) * inv) ** 2, 4.0)
        E = np.asarray(li.color, np.float32) * np.float32(li.intensity) * w[:, None]
        D += E
        if glossy:
            hv = L * inv[:, None] + view
            nh = np.einsum("ij,ij->i", n, hv) / np.maximum(
                np.sqrt(np.einsum("ij,ij->i", hv, hv)), 1e-9)
            sp = spec * (shin + 8) / 16 * np.clip(nh, 0, 1) ** shin
            S += E * sp[:, None]
    return D, S
