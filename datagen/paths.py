"""Locations of the files the project ships (meshes/, part_specs/), the cache folder and the
atomic write helpers."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
REPO_DIR = PACKAGE_DIR.parent


def _shipped(name: str) -> Path:
    """A folder the project ships: inside an installed wheel `datagen/shipped/<name>`
    (package data, found with importlib.resources), in a source checkout `<repo>/<name>`."""
    from importlib.resources import files

    installed = Path(str(files("datagen"))) / "shipped" / name
    return installed if installed.is_dir() else REPO_DIR / name


def meshes_dir() -> Path:
    """Directory of shipped meshes (override with DATAGEN_MESHES)."""
    return Path(os.environ.get("DATAGEN_MESHES") or _shipped("meshes"))


def specs_dir() -> Path:
    """Directory of shipped part specs (override with DATAGEN_SPECS)."""
    return Path(os.environ.get("DATAGEN_SPECS") or _shipped("part_specs"))


def cache_dir() -> Path:
    """Where derived files are cached: part meshes for pybullet, collision shapes, textures,
    specs of unannotated shapes (override with DATAGEN_CACHE)."""
    from datagen.errors import InputError

    xdg = os.environ.get("XDG_CACHE_HOME", "")
    # an empty variable is unset (not the working folder); XDG wants an absolute path
    base = Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache"
    path = Path(os.environ.get("DATAGEN_CACHE") or base / "datagen")
    if path.exists() and not path.is_dir():
        raise InputError("the cache folder (DATAGEN_CACHE, else XDG_CACHE_HOME/datagen) is a "
                         "file: point it at a folder", path)
    return path


#: every temporary file datagen writes in an output folder starts with this; a run killed
#: between writing one and renaming it leaves it behind, and `--resume` removes it
TMP_PREFIX = ".tmp-"


def umask() -> int:
    """The process umask, read without changing it (os.umask would, for every thread)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o022


FILE_MODE = 0o666 & ~umask()  # what open() would give; mkstemp alone gives 0600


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


def files_digest(paths: list[Path], content: bool = False) -> str:
    """Digest of a list of input files: by name, size and modification time, or (with
    `content`) by their bytes. Goes into a run's config digest, so --resume refuses a run
    whose inputs changed."""
    import hashlib

    def of_bytes() -> str:
        h = hashlib.sha256()
        for p in paths:
            h.update(str(p).encode())
            h.update(Path(p).read_bytes())
        return h.hexdigest()[:16]

    if content:
        return digest_by_stat("files", paths, "", of_bytes)
    h = hashlib.sha256()
    for p in paths:
        h.update(str(p).encode())
        st = Path(p).stat()
        h.update(f"{st.st_size}:{st.st_mtime_ns}".encode())
    return h.hexdigest()[:16]


_STAT_DIGESTS: dict[str, str] = {}


def digest_by_stat(kind: str, paths: Sequence[Path], extra: str, compute: Callable[[], str]
                   ) -> str:
    """`compute()`, a digest of the bytes of `paths` (and of `extra`), computed once for
    files in the same state: kept in memory and in cache_dir()/digests, under what stat
    says of each file (path, size, modification and change times in ns, inode, device).
    Rewriting a file changes its change time (which no program can set back), so a
    changed file is hashed anew; an unchanged one is not read again. A labelling run
    hashes its dataset's meshes this way (~35 MB for YCB-Video's 21: ~45 ms a run)."""
    import hashlib

    h = hashlib.sha256(f"{kind}\0{extra}".encode())
    for p in paths:
        st = os.stat(p)
        # the path as given too: `compute` may hash the name as it was spelled
        h.update(f"\0{p}\0{os.path.abspath(p)}\0{st.st_size}:{st.st_mtime_ns}:"
                 f"{st.st_ctime_ns}:{st.st_ino}:{st.st_dev}".encode())
    key = h.hexdigest()
    if key in _STAT_DIGESTS:
        return _STAT_DIGESTS[key]
    path = cache_dir() / "digests" / key
    try:
        value = path.read_text().strip()
    except (OSError, UnicodeDecodeError):
        value = ""
    if not (16 <= len(value) <= 64 and all(c in "0123456789abcdef" for c in value)):
        # absent, or not a digest (a truncated or foreign file): hashed anew, rewritten
        value = compute()
        try:
            atomic_write_text(path, value)
        except OSError:  # a read-only cache: hashed again next time
            pass
    _STAT_DIGESTS[key] = value
    return value


def link_file(link: Path, target: Path) -> None:
    """`link` made a symbolic link to `target` (relative, so the two folders can move
    together), atomically; an existing link is replaced."""
    link = Path(link)
    link.parent.mkdir(parents=True, exist_ok=True)
    rel = os.path.relpath(Path(target).resolve(), link.parent.resolve())
    tmp = link.with_name(f"{TMP_PREFIX}{link.name}.{os.getpid()}")
    tmp.unlink(missing_ok=True)
    os.symlink(rel, tmp)
    os.replace(tmp, link)


def remove_stale_temps(root: Path) -> int:
    """Delete the temporary files a killed run left under `root`; returns how many."""
    n = 0
    for p in Path(root).rglob(f"{TMP_PREFIX}*"):
        if p.is_file():
            p.unlink(missing_ok=True)
            n += 1
    return n


# -- paths and names that come from data ---------------------------------------------------------
def resolved(path: Path | str) -> Path:
    """`path` with its links resolved; a loop of links (pathlib raises RuntimeError, or
    OSError ELOOP) is refused in one line naming it."""
    import errno

    from datagen.errors import InputError

    try:
        return Path(path).resolve()
    except RuntimeError:
        pass
    except OSError as e:
        if e.errno != errno.ELOOP:
            raise
    raise InputError("a loop of links (it leads back to itself)", path)


def inside(root: Path, rel: str, what: str, where: str | Path | None = None) -> Path:
    """`root / rel` resolved, refused unless it stays inside `root`: a path from data (a COCO
    file_name, an image-set line, a key) may not be absolute nor climb out with `..` or a
    link. Checked before the file is looked at, so the error says nothing about files
    outside `root`."""
    from datagen.errors import InputError

    if not isinstance(rel, str) or not rel or "\x00" in rel:
        raise InputError(f"{what} {rel!r} is not a usable relative path", where)
    p = Path(rel)
    if p.is_absolute() or ".." in p.parts:
        raise InputError(f"{what} {rel!r} must be a path inside {root} (no absolute path, "
                         "no '..')", where)
    if not p.parts:
        raise InputError(f"{what} {rel!r} names no file", where)
    base = resolved(root)
    full = resolved(base / p)
    if not full.is_relative_to(base):
        raise InputError(f"{what} {rel!r} leads outside {root} (through a link)", where)
    return full


def relative_path(rel: object, what: str, where: str | Path | None = None) -> Path:
    """A relative path from data (a COCO file_name) that may not be absolute nor climb with
    '..'; unlike `inside`, links are followed (parts-from-poses links its images to the
    dataset they came from)."""
    from datagen.errors import InputError

    if not isinstance(rel, str) or not rel or "\x00" in rel:
        raise InputError(f"{what} {rel!r} is not a usable relative path", where)
    p = Path(rel)
    if p.is_absolute() or ".." in p.parts:
        raise InputError(f"{what} {rel!r} is not a path inside the output (no absolute path, "
                         "no '..')", where)
    if not p.parts:  # ".", "./": the folder itself, not a file in it
        raise InputError(f"{what} {rel!r} names no file", where)
    return p


def decimal(text: object, max_len: int = 9) -> int | None:
    """The number a name from data spells in ASCII digits (a BOP scene folder "000048", a
    frame file "000017", a JSON key), or None: str.isdigit() also takes "²", which int()
    refuses, and "٣", which int() reads as 3."""
    if isinstance(text, str) and 0 < len(text) <= max_len and text.isascii() and \
            text.isdigit():
        return int(text)
    return None


def slug(name: str, max_len: int = 64) -> str:
    """A file-name-safe version of a name from data: letters, digits, '-', '_' and '.'
    kept, anything else '_', no leading dot, at most `max_len` characters, never empty."""
    out = "".join(c if c.isascii() and (c.isalnum() or c in "-_.") else "_" for c in name)
    out = out.lstrip(".")[:max_len]
    return out or "_"


def path_forms(path: Path) -> tuple[Path, Path]:
    """A path as spelled (absolute, `.` and `..` folded) and with its links resolved: two
    paths are compared in both forms, so a folder reached through a link compares the same
    as reached directly, and a link compares as itself too (replacing a link replaces it,
    not what it points to)."""
    return Path(os.path.abspath(path)), resolved(path)


def relative_to(path: Path, root: Path) -> Path:
    """`path` relative to `root`, both with their links resolved (so a folder reached through
    a link gives the same answer as reached directly); the resolved `path` itself where it
    lies outside `root` (a dataset's models/ may be a link to a folder elsewhere)."""
    p, r = resolved(path), resolved(root)
    return p.relative_to(r) if p.is_relative_to(r) else p


# -- config and data files ----------------------------------------------------------------------
def read_text(path: Path, what: str = "file") -> str:
    """A text file as UTF-8; InputError (one line) when missing, unreadable or not UTF-8."""
    from datagen.errors import InputError

    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{what} not found", path) from None
    except IsADirectoryError:
        raise InputError(f"{what} is a folder, not a file", path) from None
    except UnicodeDecodeError as e:
        raise InputError(f"{what} is not UTF-8 text (byte {e.start})", path) from None
    except OSError as e:
        raise InputError(f"{what} cannot be read: {e.strerror}", path) from None


def read_yaml(path: Path, what: str = "YAML file") -> object:
    """safe_load of a YAML file that also refuses duplicate keys (PyYAML keeps the last)."""
    import yaml

    from datagen.errors import InputError

    class _Loader(yaml.SafeLoader):
        pass

    def mapping(loader: yaml.SafeLoader, node: yaml.MappingNode) -> dict:
        keys = set()
        for k, _ in node.value:
            key = loader.construct_object(k)
            if key in keys:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", k.start_mark)
            keys.add(key)
        return loader.construct_mapping(node)

    _Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    text = read_text(path, what)
    if getattr(yaml, "CSafeLoader", None) is not None:  # libyaml: ~10x faster (specs)
        class _CLoader(yaml.CSafeLoader):
            pass

        _CLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
        try:
            return yaml.load(text, Loader=_CLoader)  # noqa: S506 - a SafeLoader subclass
        except (yaml.YAMLError, RecursionError):
            pass  # told as the pure-Python parser tells it (its lines and wording)
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise InputError(f"broken YAML{at}: {getattr(e, 'problem', None) or e}", path) from None
    except RecursionError:
        raise InputError("broken YAML: nested too deeply", path) from None


class _DuplicateKey(ValueError):
    pass


def _unique_keys(pairs: list[tuple[str, object]]) -> dict:
    d = dict(pairs)
    if len(d) != len(pairs):
        seen: set[str] = set()
        for k, _ in pairs:
            if k in seen:
                raise _DuplicateKey(k)
            seen.add(k)
    return d


def read_json(path: Path, what: str = "JSON file") -> object:
    """A JSON file, refusing an object with a key twice (json, like COCO's own readers
    would not, keeps the last: one of the two would be lost without a word)."""
    import json

    from datagen.errors import InputError

    text = read_text(path, what)
    try:
        return json.loads(text, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as e:
        raise InputError(f"invalid JSON: {e}", path) from None
    except _DuplicateKey as e:
        raise InputError(f"invalid JSON: the key {str(e)[:80]!r} appears twice in one object",
                         path) from None
    except RecursionError:
        raise InputError("invalid JSON: nested too deeply", path) from None


def glob_escape(text: str) -> str:
    import glob

    return glob.escape(text)


def installed_version(dist: str) -> str:
    """The installed version of distribution `dist` (a package of the same name), from its
    `<dist>-<version>.dist-info` folder beside the package, without importing either:
    importlib.metadata alone costs ~25 ms of a run's start-up. Falls back to
    importlib.metadata where there is no such folder (an egg, a source tree)."""
    import importlib.util

    spec = importlib.util.find_spec(dist)
    if spec is not None and spec.origin:
        site = Path(spec.origin).resolve().parent.parent
        found = sorted(site.glob(f"{dist}-*.dist-info"))
        if len(found) == 1:
            return found[0].name[len(dist) + 1:-len(".dist-info")]
    from importlib.metadata import version

    return version(dist)
