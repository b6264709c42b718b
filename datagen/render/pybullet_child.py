"""The process that draws for `pybullet_drawer.PybulletDrawer`: one pybullet client (EGL or
TinyRenderer, `pybullet_backend.Renderer`), the bodies of one scene at a time.

pybullet keeps every mesh and texture file it has read for the life of the process (also
past `removeBody`, `resetSimulation` and a new client: measured, a 1024 x 1024 texture
grew the process by 3 MB with TinyRenderer and 11 MB with EGL), and every scene brings new
textures (its room, DR patterns). So the drawing happens here, in a process the drawer
replaces once it has read enough; the images do not depend on which process drew them.

Messages (pickled tuples over the socket whose descriptor is argv[1]):
  ("build", root, [Placed, ...])  -> ("built", number of bodies, CPU s)
  ("draw", K, width, height, T_cam_world, Light, supersample)
      -> ("image", rgb (sH, sW, 3) uint8, drawn (sH, sW) bool,
          index (H, W) int32: the tag drawn at each pixel centre's sample, -1 = nothing,
          CPU s)
(CPU s: the process's CPU time so far, for benchmarks: a parent's clock does not see it.)
  ("quit",)
On start it sends ("ready", backend used, GL_RENDERER, CPU s) or ("error", one line).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np


def _serve(conn: Any, backend: str) -> None:  # noqa: ANN401 - a multiprocessing Connection
    from datagen.geometry.camera import Camera
    from datagen.render.pybullet_backend import Renderer

    try:
        r = Renderer(backend=backend, on_cpu="egl")  # type: ignore[arg-type]
    except RuntimeError as e:
        conn.send(("error", str(e)))
        return
    conn.send(("ready", r.used, r.gl_renderer, time.process_time()))
    bc = r.bc
    shapes: dict[tuple, int] = {}  # (obj, rgba) -> visual shape: made once per process
    bodies: list[int] = []
    lut = np.full(1, -1, np.int32)
    while True:
        try:
            msg = conn.recv()
        except EOFError:  # the drawer's process is gone
            return
        if msg[0] == "quit":
            return
        if msg[0] == "build":
            _, root, placed = msg
            for b in bodies:
                r.remove(b)
            bodies = []
            tags: dict[int, int] = {}
            for p in placed:
                key = (p.obj, p.rgba)
                if key not in shapes:
                    shapes[key] = bc.createVisualShape(bc.GEOM_MESH,
                                                       fileName=str(Path(root) / p.obj),
                                                       rgbaColor=list(p.rgba))
                uid = bc.createMultiBody(baseVisualShapeIndex=shapes[key],
                                         basePosition=list(p.position),
                                         baseOrientation=list(p.orientation))
                bodies.append(uid)
                tags[uid] = p.tag
            lut = np.full(max(tags, default=0) + 2, -1, np.int32)  # last entry: not ours
            for uid, tag in tags.items():
                lut[uid] = tag
            conn.send(("built", len(bodies), time.process_time()))
            continue
        _, K, w, h, T_cam_world, light, s = msg
        cam = Camera(np.asarray(K), int(w), int(h))
        rgba, _, seg = r.draw_raw(cam.scaled(s) if s > 1 else cam, T_cam_world, light)
        drawn = seg >= 0
        body = np.where(drawn, seg & 0xFFFFFF, len(lut) - 1)
        body = np.minimum(body, len(lut) - 1)
        k = s // 2  # the sample nearest each pixel centre (the centre itself for odd s)
        index = lut[body[k::s, k::s]]
        conn.send(("image", np.ascontiguousarray(rgba[..., :3]), drawn, index,
                   time.process_time()))


def main() -> None:
    from multiprocessing.connection import Connection

    fd, backend = int(sys.argv[1]), sys.argv[2]
    conn = Connection(fd)
    try:
        _serve(conn, backend)
    finally:
        conn.close()
        os._exit(0)  # no interpreter teardown: pybullet's atexit would print and may crash


if __name__ == "__main__":
    main()
