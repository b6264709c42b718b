"""Lights of rendered scenes: PR (a warm-white light per scene, shadows on) and DR (anything
plausible, one or several lights per view)."""

from __future__ import annotations

import dataclasses

import numpy as np

from datagen.render.lighting import Light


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


def dr_lights(rng: np.random.Generator, k: int) -> list[Light]:
    """k random lights whose intensities share one budget: the sum of their renders keeps
    the ambient level of one light and averages the directional parts."""
    lights = [scene_light(rng, pr=False) for _ in range(k)]
    if k == 1:
        return lights
    return [dataclasses.replace(li, intensity=li.intensity / k) for li in lights]
