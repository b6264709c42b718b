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


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to `path` via a temp file in the same directory and an atomic rename.

    A reader (or a resumed run) never sees a half-written file: either the old content,
    nothing, or the complete new content.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))
