"""`--renderer pybullet`: the colour image drawn by pybullet (its EGL plugin, or
TinyRenderer) from the very scene the ray caster labels (`recorded.RecordedScene`), the
fast path for large domain-randomized sets.

`PybulletDrawer` (a `recorded.Drawer`) turns each recorded surface into a body (files and
lights: `pybullet_scene`) in a child process that holds the pybullet client
(`pybullet_child`: pybullet never frees a texture it has read, so that process is replaced
after `CHILD_BUDGET` bytes of new files), and per view draws the colour image and the
segmentation at `supersample` x the resolution. Here the image gets its light's gain in
linear light, is area-averaged to the native resolution (anti-aliasing of the colour image
only: the labels and depth stay the ray caster's, at the pixel centres), and a background
(DR) shows where nothing was drawn, in proportion. The segmentation's sample at each pixel
centre names the surface's tag: `recorded.index_agreement` checks it against the masks.

Backends: "egl" (the plugin must load and draw a test box, else the run is refused),
"tiny", or "auto": EGL where the plugin loads and draws, TinyRenderer otherwise. Here (no
GPU) EGL runs on Mesa's llvmpipe. What each shows is in docs/usage.md (Renderers).
"""

from __future__ import annotations

import atexit
import logging
import shutil
import socket
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np

from datagen.errors import InputError
from datagen.geometry.camera import Camera
from datagen.render.lighting import TO_LINEAR, from_linear
from datagen.render.pybullet_scene import SceneFiles, fit_light
from datagen.render.recorded import Drawn, RecordedScene
from datagen.render.shading import Lighting

log = logging.getLogger(__name__)

Backend = Literal["auto", "egl", "tiny"]
BACKENDS: tuple[str, ...] = ("auto", "egl", "tiny")
#: the child process is replaced (between scenes) once it has read this many bytes of
#: files it had not read before (pybullet keeps them all, see pybullet_child)
CHILD_BUDGET = 1 << 30


@dataclass(frozen=True)
class PybulletSettings:
    backend: Backend = "auto"
    supersample: int = 1  # colour samples per pixel along each axis (the whole image)


class _Child:
    """One pybullet process and its socket."""

    def __init__(self, backend: str, log_path: Path) -> None:
        from multiprocessing.connection import Connection

        mine, theirs = socket.socketpair()
        with open(log_path, "ab") as err:  # its C-level banners and any traceback
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "datagen.render.pybullet_child", str(theirs.fileno()),
                 backend], pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL,
                stdout=err, stderr=err)
        theirs.close()
        self.conn = Connection(mine.detach())
        self.log_path = log_path
        self.read: set[str] = set()  # files it has read
        self.bytes = 0
        self.cpu_s = 0.0  # its CPU time as last reported
        reply = self.call()
        if reply[0] == "error":
            self.close()
            raise RuntimeError(reply[1])
        self.used, self.gl_renderer = str(reply[1]), str(reply[2])
        self.cpu_s = self.start_cpu_s = float(reply[3])  # start-up: imports, EGL

    def call(self, *msg: Any) -> tuple:  # noqa: ANN401 - pickled values
        try:
            if msg:
                self.conn.send(msg)
            return self.conn.recv()
        except (EOFError, OSError):
            tail = self.log_path.read_text(errors="replace").strip().splitlines()[-3:]
            raise RuntimeError("the pybullet drawing process stopped (exit "
                               f"{self.proc.poll()}): {' | '.join(tail)}") from None

    def close(self) -> None:
        try:
            self.conn.send(("quit",))
        except OSError:
            pass
        self.conn.close()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


class PybulletDrawer:
    """The worker's pybullet drawer. Not thread-safe; one per process."""

    name = "pybullet"

    def __init__(self, settings: PybulletSettings) -> None:
        self.settings = settings
        self._tmp = Path(tempfile.mkdtemp(prefix="datagen-pybullet-"))
        self._files = SceneFiles(self._tmp / "files")
        self._child: _Child | None = _Child(settings.backend, self._tmp / "child.log")
        self.used, self.gl_renderer = self._child.used, self._child.gl_renderer
        self._built: object = None  # the RecordedScene whose bodies the child holds
        self._centre = np.zeros(3)
        self.restarts = 0
        self._retired_cpu_s = 0.0  # CPU time of the child processes replaced so far
        atexit.register(self.close)
        log.info("pybullet drawer: %s%s", self.used,
                 f" ({self.gl_renderer})" if self.gl_renderer else "")

    @property
    def child_cpu_s(self) -> float:
        """CPU seconds its drawing processes have used (benchmarks: process_time() here
        does not count them)."""
        return self._retired_cpu_s + (self._child.cpu_s if self._child is not None else 0.0)

    def close(self) -> None:
        if self._child is not None:
            self._child.close()
            self._child = None
        shutil.rmtree(self._tmp, ignore_errors=True)
        atexit.unregister(self.close)

    def _build(self, scene: RecordedScene) -> None:
        assert self._child is not None
        if self._child.bytes > CHILD_BUDGET:  # a fresh process: what pybullet kept goes
            self._retired_cpu_s += self._child.cpu_s
            self._child.close()
            self._child = _Child(self.settings.backend, self._tmp / "child.log")
            self.restarts += 1
        placed = self._files.placed(scene.surfaces)
        child = self._child
        for p in placed:
            for f in p.files:
                if f not in child.read:
                    child.read.add(f)
                    child.bytes += (self._files.root / f).stat().st_size
        child.cpu_s = child.call("build", str(self._files.root), placed)[2]
        tagged = [s.T_world_local[:3, 3] for s in scene.surfaces if s.tag > 0]
        every = [s.T_world_local[:3, 3] for s in scene.surfaces]
        self._centre = np.mean(tagged or every or [np.zeros(3)], axis=0)
        self._built = scene

    def draw(self, scene: RecordedScene, cam: Camera, T_cam_world: np.ndarray,
             lighting: Lighting, seed: int = 0, background: np.ndarray | None = None
             ) -> Drawn:
        """The colour image of `scene` from T_cam_world (OpenCV camera frame); `background`
        (H, W, 3) uint8 where no surface is drawn; `seed` is unused (nothing is random)."""
        if self._child is None:
            raise RuntimeError("this PybulletDrawer is closed")
        if self._built is not scene:
            self._build(scene)
        light, gain = fit_light(lighting, self._centre, self.used == "egl", lighting.shadows)
        s = int(self.settings.supersample)
        _, rgb, drawn, index, cpu = self._child.call("draw", cam.K, cam.width, cam.height,
                                                     T_cam_world, light, s)
        self._child.cpu_s = cpu
        return Drawn(_finish(rgb, drawn, gain, s, background), np.maximum(index, 0))


def _finish(rgb: np.ndarray, drawn: np.ndarray, gain: np.ndarray, s: int,
            background: np.ndarray | None) -> np.ndarray:
    """The drawn (sH, sW) colour with `gain` (linear light), nothing where nothing was
    drawn, area-averaged to (H, W), over `background` by the share not drawn."""
    if s == 1:  # one table per channel: no float image
        lut = from_linear(TO_LINEAR[:, None] * gain[None, :]).reshape(1, 256, 3)
        out = cv2.LUT(rgb, lut)
        out[~drawn] = 0 if background is None else background[~drawn]
        return out
    lin = TO_LINEAR[rgb] * gain
    lin[~drawn] = 0.0
    h, w = rgb.shape[0] // s, rgb.shape[1] // s
    lin = cv2.resize(lin, (w, h), interpolation=cv2.INTER_AREA)
    if background is not None:
        cover = cv2.resize(drawn.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
        lin += TO_LINEAR[background] * (1.0 - cover)[..., None]
    return from_linear(lin)


def check_backend(backend: str) -> None:
    """Refuse, before anything is written, a backend this machine cannot draw with:
    "egl" when the plugin does not load or draw (auto falls back to TinyRenderer)."""
    if backend != "egl":
        return
    tmp = Path(tempfile.mkdtemp(prefix="datagen-pybullet-probe-"))
    try:
        _Child("egl", tmp / "child.log").close()
    except RuntimeError as e:
        raise InputError(f"pybullet.backend: egl, but {e} (use auto or tiny)") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def pybullet_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pybullet")
    except PackageNotFoundError:
        return "unknown"
