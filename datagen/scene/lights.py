"""Lights of rendered scenes: the area lights of the shaded colour image
(datagen.render.shading) of `datagen render` and the capture samples, PR and DR."""

from __future__ import annotations

import dataclasses

import numpy as np

from datagen.render.shading import AreaLight, Lighting, kelvin_rgb


def _above(rng: np.random.Generator, target: np.ndarray, el_deg: tuple[float, float],
           dist: tuple[float, float]) -> tuple[float, float, float]:
    az = rng.uniform(0, 2 * np.pi)
    el = np.radians(rng.uniform(*el_deg))
    r = rng.uniform(*dist)
    p = target + r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return (float(p[0]), float(p[1]), float(p[2]))


#: PR: the share of a table top's light that is the room's indirect light (ceiling, walls,
#: floor: the ambient term), drawn per scene. Fitted on bench/rgb_realism.py's frames with
#: textures baked from the real clips (`--bake-frames 1-10`: print and colour as the real
#: camera saw them, so only the light differs): real YCB-Video rooms are lit almost
#: evenly; the objects' camera-facing sides are 0.73 (0000) and 0.29 (0001) of the table's
#: linear luminance, the floor 0.71 of the desk's. With a share of 0.14 (5-30 %, as
#: before) ours were 0.33, 0.17 and 0.19; at 0.5 / 0.7 / 0.85: 0.50 / 0.62 / 0.67, 0.23 /
#: 0.24 / 0.25 and 0.58 / 0.76 / 0.87 (all ambient: 0.71, 0.25, 1.00); with this range
#: 0.53, 0.22 and 0.78 (0.6-0.9: 0.55, 0.22, 0.83). The lights keep 15-50 %: the real
#: frames show soft shadows, and the share's upper end leaves them. (Measured on the
#: lighting `xtion` draws with, before the camera; the ratios of medians over 10 frames.)
PR_AMBIENT_SHARE = (0.5, 0.85)


def irradiance_up(lights: tuple[AreaLight, ...], at: np.ndarray) -> float:
    """The lights' irradiance (brightest channel, linear) on an upward surface at `at`,
    unshadowed: intensity x (reference / d)^2 x cos of the light's angle from the vertical."""
    e = 0.0
    for li in lights:
        p = np.asarray(li.position, np.float64) - np.asarray(at, np.float64)
        d = max(float(np.linalg.norm(p)), 1e-6)
        e += li.intensity * max(li.color) * (li.reference_m / d) ** 2 * max(p[2] / d, 0.0)
    return e


def pr_lighting(rng: np.random.Generator, target: np.ndarray,
                count: tuple[int, int] = (1, 3)) -> Lighting:
    """PR: a key light and up to two fills from above (ceiling lamps or a window), each a
    sphere of 5-40 cm (soft shadows), 2700-6500 K, with a room's ambient light: a share
    `PR_AMBIENT_SHARE` of the table top's light at `target`."""
    k = int(rng.integers(count[0], count[1] + 1))
    lights = []
    for i in range(k):
        lights.append(AreaLight(
            _above(rng, target, (40, 85), (1.0, 2.2)), float(rng.uniform(0.05, 0.4)),
            kelvin_rgb(float(rng.uniform(2700, 6500))),
            float(rng.uniform(0.9, 1.3) if i == 0 else rng.uniform(0.2, 0.6)), 1.5))
    colour = np.asarray(kelvin_rgb(float(rng.uniform(4500, 8000))))
    # the table top's light as before the share was fitted (the lights plus an ambient
    # 0.12-0.3): the same exposure for `--rgb-sensor none`, now split by the share
    direct = irradiance_up(tuple(lights), target)
    total = direct + float(rng.uniform(0.12, 0.3))
    share = float(rng.uniform(*PR_AMBIENT_SHARE))
    scale = (1.0 - share) * total / max(direct, 1e-9)
    lights = [dataclasses.replace(li, intensity=li.intensity * scale) for li in lights]
    amb = colour * share * total
    return Lighting(tuple(lights), (float(amb[0]), float(amb[1]), float(amb[2])))


def dr_lighting(rng: np.random.Generator, target: np.ndarray, k: int) -> Lighting:
    """DR: k lights of any colour, size (0-60 cm) and strength from anywhere above the
    support, a random ambient level and exposure."""
    lights = []
    for _ in range(k):
        c = rng.uniform(0.4, 1.0, 3)
        lights.append(AreaLight(_above(rng, target, (10, 88), (0.6, 3.0)),
                                float(rng.uniform(0.0, 0.4)),
                                (float(c[0]), float(c[1]), float(c[2])),
                                float(rng.uniform(0.4, 1.6) / np.sqrt(k)), 1.5))
    amb = rng.uniform(0.03, 0.45, 3) * rng.uniform(0.6, 1.0)
    return Lighting(tuple(lights), (float(amb[0]), float(amb[1]), float(amb[2])),
                    exposure=float(rng.uniform(0.7, 1.3)))
