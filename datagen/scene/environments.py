"""The room (PR) or the support (DR) a rendered scene stands in: renderer bodies that
occlude but are no instances, built once per worker and parked between scenes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from datagen.geometry.se3 import make_T
from datagen.render.pybullet_backend import Renderer
from datagen.scene import textures
from datagen.scene.physics import Support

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
