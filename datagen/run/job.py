"""A job as the run layer sees it: independent items, each producing its files and a done
record; the records are read back in item order."""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from datagen.paths import atomic_write_text, decimal
from datagen.run.seeds import Streams

DONE_DIR = ".done"
#: the record key holding an item's input digest (left out of the records read back)
INPUT_DIGEST = "_input_digest"


@dataclass
class Job:
    """What the run layer needs from a command.

    `setup(config, out)` builds a per-process context (e.g. a renderer and loaded models;
    a `close()` method, if it has one, is called when the in-process backend is done);
    `work(ctx, index, streams)` produces item `index`, writes its files under `out` and
    returns its record (JSON-serialisable). Both must be module-level functions (picklable).
    """

    name: str
    out: Path
    seed: int
    n_items: int
    config: dict  # JSON-serialisable; its digest guards --resume against a changed config
    setup: Callable[[dict, Path], Any]
    work: Callable[[Any, int, Streams], Mapping[str, Any]]
    unit: str = "items"  # what an item is, for the progress display ("frames", "images")
    #: items per remote call on a cluster backend: >1 for items of a few ms (transmixup),
    #: so scheduling does not cost more than the work; done records stay per item
    batch: int = 1
    #: what the run reads: refused as --out (or inside it); `datasets` also refuse an --out
    #: inside them (datagen.outdir.check_output_folder)
    inputs: tuple[Path, ...] = ()
    datasets: tuple[Path, ...] = ()
    #: `item_digest(config, index)`: the digest of what item `index` is made from (its
    #: frame's poses, masks, camera), also stored by `work` in the record's INPUT_DIGEST;
    #: --resume redoes a finished item whose inputs no longer match it
    item_digest: Callable[[dict, int], str] | None = None

    def __post_init__(self) -> None:
        # absolute: Ray workers (and any process) may run in another working folder
        self.out = Path(self.out).absolute()


def kept_config(config: dict) -> dict:
    """The configuration as a run is identified by: top-level keys starting with "_" are
    execution options (e.g. whether bad frames are skipped) that may change between a kill
    and --resume."""
    return {k: v for k, v in config.items() if not k.startswith("_")}


def config_digest(config: dict) -> str:
    """Digest of the configuration (kept_config)."""
    return hashlib.sha256(json.dumps(kept_config(config), sort_keys=True).encode()
                          ).hexdigest()[:16]


def config_changes(old: object, new: dict, most: int = 6) -> list[str]:
    """What differs between the configuration a run was started with (`old`, as its marker
    keeps it; None for a run of an older datagen, which kept only the digest) and `new`:
    one entry per differing key, dotted ("render.views 3 -> 2"); the digests of inputs
    ("inputs.models.mallet") are named as changed. At most `most` entries, then a count."""
    if not isinstance(old, dict):
        return []
    a, b = _flat(old), _flat(json.loads(json.dumps(kept_config(new))))
    out = []
    for k in sorted(a.keys() | b.keys()):
        if a.get(k, _MISSING) == b.get(k, _MISSING):
            continue
        if k.startswith("inputs.") or k.split(".")[-1] == "digest":
            out.append(f"{k} changed" if k in a and k in b else
                       f"{k} {'added' if k in b else 'removed'}")
        else:
            out.append(f"{k} {_short(a.get(k, _MISSING))} -> {_short(b.get(k, _MISSING))}")
    return out if len(out) <= most else [*out[:most], f"and {len(out) - most} more"]


_MISSING = object()


def _flat(d: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def _short(v: object) -> str:
    if v is _MISSING:
        return "(not set)"
    text = json.dumps(v)
    return text if len(text) <= 40 else text[:37] + "..."


def done_path(out: Path, index: int) -> Path:
    return Path(out) / DONE_DIR / f"{index:06d}.json"


def done_indices(out: Path) -> set[int]:
    """The items with a done record (one listing of .done/, not one stat per item)."""
    folder = Path(out) / DONE_DIR
    if not folder.is_dir():
        return set()
    with os.scandir(folder) as it:
        return {int(e.name[:-5]) for e in it
                if e.name.endswith(".json") and decimal(e.name[:-5]) is not None}


def run_one(job: Job, ctx: Any, index: int) -> None:
    """Run item `index` with its streams; its files are on disk before its done record."""
    record = job.work(ctx, index, Streams(job.seed, index))
    atomic_write_text(done_path(job.out, index), json.dumps(record, sort_keys=True))



@dataclass
class Records:
    """The done records of a run, read one at a time in item order (re-iterable)."""

    out: Path
    n_items: int

    def __len__(self) -> int:
        return self.n_items

    def __iter__(self) -> Iterator[dict]:
        for i in range(self.n_items):
            rec = json.loads(done_path(self.out, i).read_text())
            rec.pop(INPUT_DIGEST, None)
            yield rec


def changed_items(job: Job, done: set[int]) -> list[int]:
    """The finished items whose inputs changed since their record was written (by the
    job's item_digest); reads every finished item's inputs again."""
    if job.item_digest is None:
        return []
    changed = []
    for i in sorted(done):
        try:
            stored = json.loads(done_path(job.out, i).read_text()).get(INPUT_DIGEST)
        except (OSError, ValueError, AttributeError):
            stored = None
        if stored is not None and stored != job.item_digest(job.config, i):
            changed.append(i)
    return changed
