"""Where a job's items run: in this process, in a pool of worker processes (each bound to
its parent's life, with its share of the cores), or on Ray (`ray_backend`). A backend only
runs items and reports each finished one; seeds, done records, resume and the merge are
`runner`'s and `job`'s, so the output does not depend on the backend."""

from __future__ import annotations

import itertools
import logging
import os
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any, Protocol

from datagen.errors import InputError
from datagen.run.job import Job, run_one

# -- per-process state for pool workers ---------------------------------------------------
_CTX: Any = None
_JOB: Job | None = None


def share_cores(workers: int) -> None:
    """Give each of `workers` processes its share of the cores for the threads a library
    starts on its own: Mesa llvmpipe (the EGL renderer without a GPU) starts one rasterizer
    thread per core in every process, and N workers x N threads on N cores lose throughput
    to switching (2 workers on 2 cores: median 17 % in paired runs). A value the user set
    is kept. Call before the library starts (before the renderer is created); the images
    do not depend on it. numpy's OpenBLAS gets one thread (`run.blas`: its threads spin on
    a busy machine, and the jobs' products, image- or cloud-sized by 3, gain nothing from
    more)."""
    from datagen.run.blas import set_blas_threads

    os.environ.setdefault("LP_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // workers)))
    set_blas_threads(1)


def die_with_parent(parent: int | None = None) -> None:
    """Make this worker process exit when its parent (pid `parent`, the one that started
    it) does (a SIGKILLed main process would otherwise leave its pool workers alive, each
    holding its renderer and models): Linux's PR_SET_PDEATHSIG where available, else a
    thread that watches the parent id. A parent that died before this call (while the
    worker was still importing) ends the worker at once."""
    import signal
    import threading

    parent = os.getppid() if parent is None else parent
    if os.getppid() != parent:
        os._exit(1)
    try:
        import ctypes

        if ctypes.CDLL(None).prctl(1, signal.SIGKILL) == 0 and os.getppid() == parent:
            return  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="datagen-parent-watch").start()


def _init_worker(parent: int, workers: int, job_pickle: bytes) -> None:
    """A pool worker's set-up. The job comes pickled: unpickling it imports the job's
    modules (renderer, open3d: seconds), which happens only once the worker is bound to
    its parent's life."""
    global _CTX, _JOB
    import pickle

    die_with_parent(parent)
    job: Job = pickle.loads(job_pickle)  # noqa: S301 - our own parent's job
    logging.basicConfig(level=logging.WARNING)
    share_cores(workers)
    _JOB = job
    _CTX = job.setup(job.config, job.out)


def _do_item(index: int) -> int:
    """Run one item in a pool worker; returns the worker's pid (for per-worker rates)."""
    assert _JOB is not None
    run_one(_JOB, _CTX, index)
    return os.getpid()


class Backend(Protocol):
    """Executes `job` for `indices`, calling `tick(worker)` after each finished item, where
    `worker` names the process (or node) that did it."""

    def run(self, job: Job, indices: list[int], tick: Callable[[Hashable], None]) -> None: ...


@dataclass
class LocalBackend:
    """In-process for 1 worker, a process pool (one context per process) otherwise."""

    workers: int = 1

    def run(self, job: Job, indices: list[int], tick: Callable[[Hashable], None]) -> None:
        if not indices:
            return
        if self.workers <= 1:
            from datagen.run.blas import one_blas_thread

            with one_blas_thread():  # as share_cores gives a pool worker; restored after
                ctx = job.setup(job.config, job.out)
                try:
                    for i in indices:
                        run_one(job, ctx, i)
                        tick(os.getpid())
                finally:
                    if hasattr(ctx, "close"):  # free renderer/physics clients here
                        ctx.close()
            return
        import multiprocessing as mp
        import pickle
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=mp.get_context("spawn"),
                                   initializer=_init_worker,
                                   initargs=(os.getpid(), self.workers, pickle.dumps(job)))
        todo = iter(indices)
        try:
            # a bounded window of submitted items: memory does not grow with the run
            first = itertools.islice(todo, 4 * self.workers)
            pending = {pool.submit(_do_item, i) for i in first}
            while pending:
                # each finished item is replaced at once and timed when it finishes
                # (FIRST_EXCEPTION waited for the whole window or 0.5 s: workers idled at
                # each window's end, and completions were timed in batches)
                done, pending = wait(pending, return_when=FIRST_COMPLETED, timeout=0.5)
                for f in done:
                    tick(f.result())  # re-raises a worker's error here
                pending |= {pool.submit(_do_item, i)
                            for i in itertools.islice(todo, len(done))}
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)  # stop at the first error
            raise
        pool.shutdown(wait=True)


def make_backend(name: str = "local", workers: int = 1,
                 address: str | None = None) -> Backend:
    """The backend a command line asks for: "local" (in-process for 1 worker, else a process
    pool) or "ray" (a local Ray with `workers` CPUs, or the cluster at `address`)."""
    if name == "local":
        if address:
            raise InputError("--ray-address needs --backend ray")
        return LocalBackend(workers)
    if name == "ray":
        from datagen.run.ray_backend import RayBackend

        return RayBackend(address=address or None, workers=workers if not address else None)
    raise InputError(f"unknown backend {name!r} (local or ray)")
