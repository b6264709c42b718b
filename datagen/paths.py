"""Locations of the files the project ships (meshes/, part_specs/), the cache folder and the
atomic write helpers."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
REPO_DIR = PACKAGE_DIR.parent


def meshes_dir() -> Path:
    """Directory of shipped meshes (override with DATAGEN_MESHES)."""
    return Path(os.environ.get("DATAGEN_MESHES", REPO_DIR / "meshes"))


def specs_dir() -> Path:
    """Directory of shipped part specs (override with DATAGEN_SPECS)."""
    return Path(os.environ.get("DATAGEN_SPECS", REPO_DIR / "part_specs"))


def cache_dir() -> Path:
    """Where derived files are cached: part meshes for pybullet, collision shapes, textures,
    specs of unannotated shapes (override with DATAGEN_CACHE)."""
    default = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "datagen"
    return Path(os.environ.get("DATAGEN_CACHE", default))


#: every temporary file datagen writes in an output folder starts with this; a run killed
#: between writing one and renaming it leaves it behind, and `--resume` removes it
TMP_PREFIX = ".tmp-"


def _umask() -> int:
    """The process umask, read without changing it (os.umask would, for every thread)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o022


FILE_MODE = 0o666 & ~_umask()  # what open() would give; mkstemp alone gives 0600


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to `path` via a temp file in the same directory and an atomic rename.

    A reader (or a resumed run) never sees a half-written file: either the old content,
    nothing, or the complete new content. The file gets the mode the umask allows.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            os.fchmod(f.fileno(), FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def remove_stale_temps(root: Path) -> int:
    """Delete the temporary files a killed run left under `root`; returns how many."""
    n = 0
    for p in Path(root).rglob(f"{TMP_PREFIX}*"):
        if p.is_file():
            p.unlink(missing_ok=True)
            n += 1
    return n
