"""One pybullet client, as an object: every pybullet function called through it gets this
client's id (as Kubric's `_BulletClient`), C-level banners are silenced, and the EGL plugin's
bookkeeping lives here. The physics drop and the renderer each own one client.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import os
from collections.abc import Iterator
from typing import Any


@contextlib.contextmanager
def quiet_fds(capture: list[str] | None = None) -> Iterator[None]:
    """Silence C-level stdout/stderr (pybullet and the EGL plugin print banners); with
    `capture`, what was printed is appended to it."""
    import tempfile

    saved = [os.dup(1), os.dup(2)]
    sink = tempfile.TemporaryFile() if capture is not None else None
    target = sink.fileno() if sink is not None else os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(target, 1)
        os.dup2(target, 2)
        yield
    finally:
        import ctypes

        ctypes.CDLL(None).fflush(None)  # C stdio buffers would print after we restore fds
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved:
            os.close(fd)
        if sink is not None:
            assert capture is not None
            sink.seek(0)
            capture.append(sink.read().decode(errors="replace"))
            sink.close()
        else:
            os.close(target)


@functools.cache
def pybullet_module():  # noqa: ANN201 - the pybullet module
    with quiet_fds():
        import pybullet

    return pybullet


#: clients that loaded the EGL plugin: disconnecting one of them tears down the plugin's
#: shared GL context, after which every other EGL client returns its last image again.
#: So a client is only disconnected when it is the last one; until then it is kept as it is
#: ("retired"; resetSimulation on it would break the others too).
_EGL_LIVE: set[int] = set()
_EGL_RETIRED: set[int] = set()

#: module-level pybullet functions that take no physicsClientId
_UNBOUND = frozenset({"connect", "getQuaternionFromEuler", "getEulerFromQuaternion",
                      "computeViewMatrix", "computeProjectionMatrix", "isNumpyEnabled"})


class BulletClient:
    """A pybullet DIRECT client. `client.createMultiBody(...)` is
    `pybullet.createMultiBody(..., physicsClientId=client.id)`; constants (`client.GEOM_MESH`)
    are pybullet's. Not thread-safe; one per process and purpose."""

    def __init__(self) -> None:
        p = pybullet_module()
        self._p = p
        with quiet_fds():
            self.id: int = p.connect(p.DIRECT)
        self.egl = False

    def __getattr__(self, name: str) -> Any:
        attr = getattr(pybullet_module(), name)
        if callable(attr) and name not in _UNBOUND:
            return functools.partial(attr, physicsClientId=self.id)
        return attr

    @property
    def connected(self) -> bool:
        return self.id >= 0

    def load_egl(self, banner: list[str] | None = None) -> bool:
        """Load the EGL renderer plugin into this client (before any body is created, or
        those bodies are not drawn); False when the plugin is missing or fails."""
        spec = importlib.util.find_spec("eglRenderer")
        if spec is None or spec.origin is None:
            return False
        with quiet_fds(banner):
            plugin = self._p.loadPlugin(spec.origin, "_eglRendererPlugin",
                                        physicsClientId=self.id)
        if plugin >= 0:
            self.egl = True
            _EGL_LIVE.add(self.id)
        return plugin >= 0

    def close(self) -> None:
        """Disconnect, or retire the client while other EGL clients are alive."""
        if self.id < 0:
            return
        client, self.id = self.id, -1
        p = self._p
        with quiet_fds():
            if client in _EGL_LIVE:
                _EGL_LIVE.discard(client)
                if _EGL_LIVE:
                    _EGL_RETIRED.add(client)
                    return
                for c in sorted(_EGL_RETIRED):
                    p.disconnect(c)
                _EGL_RETIRED.clear()
            p.disconnect(client)
