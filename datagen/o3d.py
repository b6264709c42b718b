"""open3d, imported without its web viewer until that is used.

`import open3d` runs `open3d.visualization.draw_plotly`, which imports dash, plotly, flask
and werkzeug: about 0.25 s of a 0.6 s import on this machine, paid by every labelling run
and never used by datagen. `load()` imports open3d with placeholder `dash` and `plotly`
modules in place, removes them again, and puts back `draw_plotly`, `draw_plotly_server` and
`get_plotly_fig` as functions that import the real module (and so dash and plotly) on
their first call. Everything else in open3d is the real, fully imported package.

Where dash or plotly is already imported, or open3d is, open3d is imported as it is.
Every use of open3d in datagen goes through `load()`.
"""

from __future__ import annotations

import contextlib
import importlib
import signal
import sys
import threading
import types
from collections.abc import Iterator
from typing import Any

_VIEWER = "open3d.visualization.draw_plotly"
_VIEWER_FUNCTIONS = ("draw_plotly", "draw_plotly_server", "get_plotly_fig")
_PLACEHOLDERS = ("dash", "plotly", "plotly.graph_objects")


def load() -> Any:  # noqa: ANN401 - the open3d module
    """The open3d module (imported on the first call)."""
    mod = sys.modules.get("open3d")
    if mod is not None:
        return mod
    if any(n in sys.modules for n in _PLACEHOLDERS):
        return _import_open3d()
    for name in _PLACEHOLDERS:
        sys.modules[name] = types.ModuleType(name, "placeholder while open3d is imported")
    sys.modules["plotly"].graph_objects = sys.modules["plotly.graph_objects"]  # type: ignore[attr-defined]
    for attr in ("html", "dcc", "Dash"):
        setattr(sys.modules["dash"], attr, None)
    try:
        mod = _import_open3d()
    finally:
        for name in _PLACEHOLDERS:
            del sys.modules[name]
        sys.modules.pop(_VIEWER, None)  # imported against the placeholders: import it anew
    vis = sys.modules.get("open3d.visualization")
    if vis is not None:
        for name in _VIEWER_FUNCTIONS:
            setattr(vis, name, _on_first_call(vis, name))
    return mod


def _import_open3d() -> Any:  # noqa: ANN401
    """`import open3d`, with a Ctrl-C during it held until it is done and raised then.
    open3d's import turns an interrupt into `ImportError: initialization failed`, and the
    half-initialised library then makes the process exit with code 1 and a page of memory
    statistics instead of the command's one abort line and code 130. (Signal handlers are
    the main thread's: elsewhere the import is not interrupted.)"""
    if threading.current_thread() is not threading.main_thread():
        return importlib.import_module("open3d")
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        mod = importlib.import_module("open3d")
    finally:
        signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)
    if caught:
        raise KeyboardInterrupt
    return mod


def _on_first_call(vis: types.ModuleType, name: str) -> Any:  # noqa: ANN401
    def viewer_function(*args: Any, **kwargs: Any) -> Any:  # noqa: ANN401
        real = importlib.import_module(_VIEWER)
        for n in _VIEWER_FUNCTIONS:  # (the import set vis.draw_plotly to the module)
            setattr(vis, n, getattr(real, n))
        return getattr(real, name)(*args, **kwargs)

    viewer_function.__name__ = viewer_function.__qualname__ = name
    viewer_function.__doc__ = f"open3d.visualization.{name}, imported on its first call."
    return viewer_function


@contextlib.contextmanager
def repeatable() -> Iterator[None]:
    """open3d on one thread inside. Its parallel reductions add their partial sums in an
    order that changes from run to run (ICP turned those last bits into poses 0.6 mm apart
    on a sample capture), and its parallel RANSAC plane fit returns a different plane of
    the same seed when the machine is busy. label-icp's odometry, support plane,
    registration and per-frame polish run inside this: two runs write the same poses."""
    o3d = load()
    n = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(1)
    try:
        yield
    finally:
        o3d.utility.set_max_threads(n)
