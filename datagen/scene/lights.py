"""Lights of rendered scenes: the area lights of the shaded colour image
(datagen.render.shading) of `datagen render` and the capture samples, PR and DR."""

from __future__ import annotations

import numpy as np

from datagen.render.shading import AreaLight, Lighting, kelvin_rgb


def _above(rng: np.random.Generator, target: np.ndarray, el_deg: tuple[float, float],
           dist: tuple[float, float]) -> tuple[float, float, float]:
    az = rng.uniform(0, 2 * np.pi)
    el = np.radians(rng.uniform(*el_deg))
    r = rng.uniform(*dist)
    p = target + r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return (float(p[0]), float(p[1]), float(p[2]))


def pr_lighting(rng: np.random.Generator, target: np.ndarray,
                count: tuple[int, int] = (1, 3)) -> Lighting:
    """PR: a key light and up to two fills from above (ceiling lamps or a window), each a
    sphere of 5-40 cm (soft shadows), 2700-6500 K, with a room's ambient light."""
    k = int(rng.integers(count[0], count[1] + 1))
    lights = []
    for i in range(k):
        lights.append(AreaLight(
            _above(rng, target, (40, 85), (1.0, 2.2)), float(rng.uniform(0.05, 0.4)),
            kelvin_rgb(float(rng.uniform(2700, 6500))),
            float(rng.uniform(0.9, 1.3) if i == 0 else rng.uniform(0.2, 0.6)), 1.5))
    amb = np.asarray(kelvin_rgb(float(rng.uniform(4500, 8000)))) * rng.uniform(0.12, 0.3)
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
