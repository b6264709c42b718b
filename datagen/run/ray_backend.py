"""The Ray backend: the same independent items, as Ray tasks on a local or remote cluster.

Each task runs one item in a Ray worker process, which builds the job's context once (the
first time it runs an item of that job) and keeps it for the items that follow, as a pool
worker does. A task writes the item's files and its done record under `--out`, so `--out`
must be a folder every node sees (a shared file system) when the cluster has several nodes.
The merge runs in the driver, from the done records, exactly as with the local pool: the
output is byte-identical for either backend, any number of workers, and `--resume` works
across backends.

Retries are Ray's: a task whose worker process dies (a node lost, killed for memory) is
retried up to `max_retries` times; an error raised by the item itself (bad input) is not,
it stops the run like it does locally.
"""

from __future__ import annotations

import atexit
import itertools
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from datagen.errors import InputError

#: contexts built in this (Ray worker) process, by job fingerprint
_CONTEXTS: dict[str, Any] = {}


def _close_contexts() -> None:
    for ctx in _CONTEXTS.values():
        if hasattr(ctx, "close"):
            ctx.close()
    _CONTEXTS.clear()


def _run_items(job: Any, key: str, indices: list[int]) -> list[str]:
    """Body of the Ray task: items `indices` of `job`; returns the worker's name
    (node:pid) once per item."""
    import ray

    from datagen.run.blas import set_blas_threads
    from datagen.run.job import run_one

    if key not in _CONTEXTS:
        if not _CONTEXTS:
            atexit.register(_close_contexts)
        set_blas_threads(1)  # as a local pool worker (run.blas)
        _CONTEXTS[key] = job.setup(job.config, job.out)
    for i in indices:
        run_one(job, _CONTEXTS[key], i)
    return [f"{ray.get_runtime_context().get_node_id()[:8]}:{os.getpid()}"] * len(indices)


#: tries of a local Ray's start-up: Ray waits a fixed 30 s for its raylet to register, which a
#: busy machine (2 cores kept busy by other work) can miss; the processes a failed start left
#: are shut down before the next try
START_TRIES = 3


def init_ray(ray: Any, **kw: Any) -> None:
    """`ray.init(**kw)`, tried again when a local node timed out during its start-up."""
    for attempt in range(START_TRIES):
        try:
            ray.init(**kw)
            return
        except Exception as e:  # Ray raises a bare Exception for this one
            if "timed out during startup" not in str(e) or kw.get("address") is not None \
                    or attempt == START_TRIES - 1:
                raise
            ray.shutdown()


@dataclass
class RayBackend:
    """Run items as Ray tasks. `address`: an existing cluster ("auto", "ray://host:10001",
    "host:6379"); None starts a local Ray with `workers` CPUs (for tests and one machine).
    `cpus_per_item` sizes a task; on a GPU node the EGL renderer needs no more than one."""

    address: str | None = None
    workers: int | None = None
    cpus_per_item: float = 1.0
    max_retries: int = 3

    def run(self, job: Any, indices: list[int], tick: Callable[[Any], None]) -> None:
        if not indices:
            return
        try:
            import ray
        except ImportError:
            raise InputError("--backend ray needs Ray: pip install 'datagen[ray]' (or "
                             "pip install ray)") from None
        started = False
        if not ray.is_initialized():
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                  "configure_logging": False}
            # each task renders with one llvmpipe thread when there is no GPU (as the local
            # pool shares the cores); a value the user set travels as it is
            env = {"LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS", "1")}
            if "DATAGEN_CACHE" in os.environ:
                env["DATAGEN_CACHE"] = os.environ["DATAGEN_CACHE"]
            kw["runtime_env"] = {"env_vars": env}
            if self.address is None:
                kw["num_cpus"] = self.workers or os.cpu_count() or 1
            try:
                init_ray(ray, address=self.address, **kw)
            except (ConnectionError, RuntimeError, ValueError) as e:
                raise InputError(f"cannot connect to Ray at {self.address}: {e}") from None
            started = True
        try:
            self._run(ray, job, indices, tick)
        finally:
            if started:
                ray.shutdown()

    def _run(self, ray: Any, job: Any, indices: list[int], tick: Callable[[Any], None]) -> None:
        from datagen.run.job import config_digest

        task = ray.remote(_run_items).options(num_cpus=self.cpus_per_item,
                                              max_retries=self.max_retries,
                                              retry_exceptions=False)
        key = f"{job.name}-{config_digest(job.config)}-{job.out}"
        job_ref = ray.put(job)
        b = max(1, job.batch)
        chunks = (indices[k:k + b] for k in range(0, len(indices), b))
        # a bounded window of tasks in flight: the driver's memory does not grow with the run
        cpus = ray.cluster_resources().get("CPU", 1.0)
        window = max(8, int(4 * cpus / self.cpus_per_item))
        pending = [task.remote(job_ref, key, c) for c in itertools.islice(chunks, window)]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
                pending += [task.remote(job_ref, key, c)
                            for c in itertools.islice(chunks, len(done))]
                for ref in done:
                    try:
                        for worker in ray.get(ref):
                            tick(worker)
                    except ray.exceptions.RayTaskError as e:
                        cause = getattr(e, "cause", None)
                        raise (cause if isinstance(cause, BaseException) else e) from None
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
