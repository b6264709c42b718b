"""Run a job's items on a backend, with per-item seeds, done records and resume.

Each item i gets its random streams (`Streams(seed, i)`: one generator per purpose, from
`SeedSequence([seed, i])`), writes its own files atomically and then its done record
`<out>/.done/<i:06d>.json` (the item's record). The merge step reads the records in item
order, so the dataset does not depend on the number of workers, on the backend (local
processes or Ray) or on where a run was killed and resumed.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import sys
import time
from collections.abc import Callable, Hashable, Iterator
from pathlib import Path
from typing import Any

from datagen.errors import InputError, RunComplete
from datagen.paths import atomic_write_text, remove_stale_temps
from datagen.run.backends import Backend, LocalBackend, make_backend, share_cores
from datagen.run.job import (
    DONE_DIR,
    Job,
    Records,
    changed_items,
    config_changes,
    config_digest,
    done_indices,
    done_path,
    kept_config,
)

log = logging.getLogger(__name__)

__all__ = ["DONE_DIR", "Backend", "Job", "LocalBackend", "Records", "check_run", "make_backend",
           "run_job", "steady_rate", "share_cores"]


MARKER = "config.json"  # in .done/: the run's job name and config digest
COMPLETE = "complete"  # in .done/: the digest of a run whose merge step finished
LOCK = "lock"  # in .done/: held (flock) by the process that runs the job


class RunLock:
    """An exclusive lock on an output folder for one run (fcntl.flock on .done/lock): a
    second run into the same --out is refused instead of racing the first."""

    def __init__(self, out: Path) -> None:
        import fcntl

        path = Path(out) / DONE_DIR / LOCK
        path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(path, "a+")  # noqa: SIM115 - held until release()
        try:
            fcntl.flock(self._f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._f.seek(0)
            holder = self._f.read().strip() or "?"
            self._f.close()
            raise InputError(f"another datagen run (pid {holder}) is writing into this "
                             "folder; wait for it or choose another --out", out) from None
        self._f.seek(0)
        self._f.truncate()
        self._f.write(str(os.getpid()))
        self._f.flush()

    def release(self) -> None:
        if not self._f.closed:
            self._f.close()  # closing the file releases the lock


def check_job(job: Job, overwrite: bool = False) -> None:
    """What can be refused before the output folder is touched."""
    from datagen.limits import MAX_ITEMS
    from datagen.outdir import check_output_folder

    if job.n_items > MAX_ITEMS:
        raise InputError(f"{job.n_items} {job.unit} in one run is over the limit of "
                         f"{MAX_ITEMS}: split the run (different --seed or --out)")
    if job.seed < 0:
        raise InputError(f"--seed {job.seed}: the seed must be 0 or more")
    check_output_folder(job.out, job.inputs, job.datasets, replace=overwrite)


def clear_output_folder(out: Path) -> None:
    """--overwrite: delete what `out` holds, after refusing the folders no one means to
    replace (the filesystem root, the home folder, the working folder or one above it).
    check_output_folder has already refused an --out that holds an input. An --out that is
    a link is replaced by a new folder: the link goes, what it points to is kept."""
    from datagen.outdir import check_replaceable

    check_replaceable(out)
    if Path(out).is_symlink():
        Path(out).unlink()
        return
    o = Path(out).resolve()
    lock = RunLock(o)  # not while another run writes there; its lock file stays
    try:
        for child in [*o.iterdir(), *(o / DONE_DIR).iterdir()]:
            if child == o / DONE_DIR or child == o / DONE_DIR / LOCK:
                continue
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child)
            else:
                child.unlink()
    finally:
        lock.release()


def _completed(out: Path) -> str | None:
    """The config digest of the run that finished in `out`, or None."""
    try:
        return (out / DONE_DIR / COMPLETE).read_text().strip() or None
    except OSError:
        return None


def check_run(job: Job, resume: bool, overwrite: bool = False) -> None:
    """Every refusal of open_run, before the output folder is touched (a command calls it
    before its own warnings, so a run that is refused warns of nothing): a non-empty folder
    is only continued with --resume, only when it is a run of the same command with the
    same configuration and inputs. The same command again over its finished run raises
    RunComplete (nothing to do); over an unfinished one it asks for --resume."""
    check_job(job, overwrite)
    if resume and overwrite:
        raise InputError("--resume continues the run in --out, --overwrite deletes it: pass "
                         "one of them")
    out = Path(job.out)
    if overwrite or not (out.is_dir() and any(out.iterdir())):
        return
    marker = out / DONE_DIR / MARKER
    if not marker.is_file():
        raise InputError("output folder is not empty and not a datagen run (no .done/config"
                         ".json): pass --overwrite to replace what it holds, or choose another "
                         "--out", out)
    try:
        m = json.loads(marker.read_text())
        name, old = m["job"], m["digest"]
    except (OSError, ValueError, KeyError, TypeError):
        raise InputError("the run marker .done/config.json is unreadable: pass --overwrite "
                         "to replace the folder, or choose another --out", out) from None
    if name != job.name:
        raise InputError(f"output folder holds a `{name}` run, not `{job.name}`: pass "
                         "--overwrite to replace it, or choose another --out", out)
    digest = config_digest(job.config)
    if not resume and old == digest and _completed(out) == digest:
        raise RunComplete(out)  # the same command, finished: re-running it is a no-op
    if old == digest:
        if not resume:
            raise InputError("output folder holds an unfinished run of this command; pass "
                             "--resume to continue it, --overwrite to replace it, or choose "
                             "another --out", out)
        return
    changes = config_changes(m.get("config"), job.config)
    what = f" ({'; '.join(changes)})" if changes else \
        " (specs, meshes, COCO file, images or options)"
    if not resume:
        raise InputError(f"output folder holds a `{name}` run with another configuration or "
                         f"inputs{what}: --resume would not fit them together; pass "
                         "--overwrite to replace it, or choose another --out", out)
    raise InputError(f"--resume with a different configuration or changed inputs{what} than "
                     "the run in this folder: the items would not fit together; run it as "
                     "before, pass --overwrite to replace it, or choose another --out", out)


def open_run(job: Job, resume: bool, overwrite: bool = False
             ) -> tuple[list[int], RunLock, bool]:
    """Claim the output folder for `job` once check_run has refused nothing: (indices still
    to do, the held lock, whether the folder started empty); with `overwrite` it is emptied
    first."""
    check_run(job, resume, overwrite)
    out = Path(job.out)
    marker = out / DONE_DIR / MARKER
    digest = config_digest(job.config)
    cleared = overwrite and out.is_dir() and any(out.iterdir())
    if cleared:
        clear_output_folder(out)
    started = not cleared and out.exists() and any(out.iterdir())
    lock = RunLock(out)
    try:
        (out / DONE_DIR / COMPLETE).unlink(missing_ok=True)  # written again when it finishes
        if started:
            stale = remove_stale_temps(out)
            if stale:
                log.info("removed %d temporary files of the killed run", stale)
        # the configuration itself too: a refused --resume names the keys that differ
        atomic_write_text(marker, json.dumps({"digest": digest, "job": job.name,
                                              "config": kept_config(job.config)},
                                             sort_keys=True))
        done = done_indices(out)
        if started:  # a finished item whose inputs changed is done again, not kept stale
            changed = changed_items(job, done)
            for i in changed:
                done_path(out, i).unlink()
                done.discard(i)
            if changed:
                log.warning("--resume: the inputs of %d finished %s changed since they were "
                            "written (e.g. item %d): they are done again", len(changed),
                            job.unit, changed[0])
    except BaseException:
        lock.release()
        raise
    return [i for i in range(job.n_items) if i not in done], lock, not started


def progress(total: int, done0: int, name: str, unit: str = "items"):
    """(tick, close): a rich bar on a terminal, a log line per ~10 % otherwise."""
    if sys.stderr.isatty() and os.environ.get("CI") is None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TaskProgressColumn,
            TextColumn,
            TimeRemainingColumn,
        )

        class Rate(TextColumn):
            def render(self, task):  # noqa: ANN001, ANN201
                speed = task.finished_speed or task.speed
                return super().render(task) if speed is None else f"{speed:.1f} {unit}/s"

        prog = Progress(TextColumn(name), BarColumn(), MofNCompleteColumn(),
                        TaskProgressColumn(), Rate(""), TimeRemainingColumn(), transient=False)
        prog.start()
        task = prog.add_task(name, total=total, completed=done0)
        return (lambda: prog.advance(task)), prog.stop
    state = {"n": done0, "t0": time.time(), "last": -1}

    def tick() -> None:
        state["n"] += 1
        step = max(1, total // 10)
        if state["n"] // step != state["last"] or state["n"] == total:
            state["last"] = state["n"] // step
            rate = (state["n"] - done0) / max(time.time() - state["t0"], 1e-9)
            log.info("%s: %d/%d %s (%.1f %s/s)", name, state["n"], total, unit, rate, unit)

    return tick, (lambda: None)


def steady_rate(times: list[list[float]]) -> float | None:
    """Items/s while every worker is busy past its start-up: completions after the last
    worker's first item (which carries process start-up and model loading) and up to the
    first worker's last item (after that, workers run out of items one by one and the
    rest have the machine to themselves), over that window. `times`: each worker's
    completion times. None when the window holds no completion."""
    if not times or any(not t for t in times):
        return None
    t0, t1 = max(t[0] for t in times), min(t[-1] for t in times)
    n = sum(t0 < x <= t1 for t in times for x in t)
    return n / (t1 - t0) if n and t1 > t0 else None


@contextlib.contextmanager
def remembered_interrupt() -> Iterator[Callable[[], None]]:
    """Ctrl-C (SIGINT) raises KeyboardInterrupt as Python's own handler does, and is also
    remembered: one raised where it cannot propagate (a destructor, a library's callback,
    which print "Exception ignored" and go on) is raised again by the check this yields,
    which the run calls after each finished item. Outside the main thread, or where
    another handler is installed, the check does nothing."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield lambda: None
        return
    hit = threading.Event()

    def on_sigint(signum: int, frame: Any) -> None:
        hit.set()
        signal.default_int_handler(signum, frame)

    def check() -> None:
        if hit.is_set():
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_sigint)
    try:
        yield check
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@contextlib.contextmanager
def run_job(job: Job, backend: Backend, resume: bool = False, overwrite: bool = False
            ) -> Iterator[tuple[Records, dict]]:
    """Run every pending item; inside the `with`, merge from the records (item order) while
    the folder is still locked. A run that fails before any item of a fresh folder is done
    leaves nothing behind."""
    todo, lock, fresh = open_run(job, resume, overwrite)
    created = fresh and not any(p.name != DONE_DIR for p in Path(job.out).iterdir())
    try:
        t0 = time.time()
        show, close = progress(job.n_items, job.n_items - len(todo), job.name, job.unit)
        done_at: dict[Hashable, list[float]] = {}  # worker -> completion times

        with remembered_interrupt() as interrupted:

            def tick(worker: Hashable) -> None:
                done_at.setdefault(worker, []).append(time.time())
                show()
                interrupted()  # a Ctrl-C something swallowed ends the run here

            try:
                backend.run(job, todo, tick)
                interrupted()
            finally:
                close()
        wall = time.time() - t0
        stats = {"items": job.n_items, "items_run": len(todo),
                 "resumed": job.n_items - len(todo), "wall_s": round(wall, 3),
                 "items_per_s": round(len(todo) / wall, 3) if wall else None}
        steady = steady_rate(list(done_at.values()))
        if steady is not None:
            stats["steady_items_per_s"] = round(steady, 3)
        yield Records(Path(job.out), job.n_items), stats
        atomic_write_text(Path(job.out) / DONE_DIR / COMPLETE, config_digest(job.config))
    except BaseException:
        if created and not done_indices(job.out):
            lock.release()
            shutil.rmtree(job.out, ignore_errors=True)  # nothing half-written
        raise
    finally:
        lock.release()
