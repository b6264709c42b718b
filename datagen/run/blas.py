"""The thread count of numpy's OpenBLAS, set at run time (numpy has no call for it; the
OPENBLAS_NUM_THREADS variable only counts before numpy is imported).

The jobs' matrix products are image- or cloud-sized and skinny, like the
(H x W, 3) @ (3, 3) of a view's ray directions: memory-bound, a millisecond on one thread.
OpenBLAS splits them over every core and its threads wait for each other by spinning, so
on a busy machine (the other worker, the pybullet drawing process, anything else) one such
product took 48-50 ms of CPU instead of 0.6 ms (measured on the 2-core bench machine, 20
products of (640 x 480, 3) @ (3, 3): 1 thread 0.63 ms every time, 2 threads 1.2 or 48 ms
depending on the load). The products are the same bytes for any thread count (each row is
one thread's sum; checked by digest).
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
from collections.abc import Iterator
from functools import cache

log = logging.getLogger(__name__)

#: (get, set) symbol names of the OpenBLAS builds numpy ships or links
_SYMBOLS = (("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
            ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
            ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
            ("openblas_get_num_threads", "openblas_set_num_threads"))


@cache
def _openblas() -> tuple[object, object] | None:
    """(get, set) functions of the OpenBLAS loaded in this process, or None (another BLAS,
    or none found)."""
    import numpy  # noqa: F401 - loads its BLAS

    try:
        with open("/proc/self/maps") as f:
            names = [ln.split()[-1] for ln in f if len(ln.split()) >= 6]
    except OSError:  # not Linux
        return None
    paths = sorted({n for n in names if "openblas" in n.lower() and ".so" in n})
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get, set_ in _SYMBOLS:
            if hasattr(lib, get) and hasattr(lib, set_):
                g, s = getattr(lib, get), getattr(lib, set_)
                g.restype, s.argtypes = ctypes.c_int, [ctypes.c_int]
                return g, s
    return None


def blas_threads() -> int | None:
    """OpenBLAS's thread count now, or None where it is not found."""
    fns = _openblas()
    return None if fns is None else int(fns[0]())  # type: ignore[operator]


def set_blas_threads(n: int) -> int | None:
    """Set OpenBLAS's thread count; returns the one it had (None: not found, nothing done)."""
    fns = _openblas()
    if fns is None:
        return None
    old = int(fns[0]())  # type: ignore[operator]
    fns[1](max(1, int(n)))  # type: ignore[operator]
    return old


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """OpenBLAS on one thread inside the block, its own count restored after it."""
    old = set_blas_threads(1)
    try:
        yield
    finally:
        if old is not None:
            set_blas_threads(old)
