"""The output folder of a run: what it may be (never an input, nor a folder holding one,
nor one that a link inside an input points into: check_spares_inputs), whether it may be
replaced or written, and staging a command's output beside it so that nothing half-written
is ever left in it (staged_folder)."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

from datagen.paths import TMP_PREFIX, glob_escape, path_forms, umask

#: the file a command that writes no dataset.json (sample-dataset, sample-capture, report,
#: templates) leaves in its output folder, so that --overwrite knows the folder for
#: datagen's own
MARKER = ".datagen"


def is_datagen_output(folder: Path) -> bool:
    """A folder datagen wrote: a run's `.done/config.json`, a `dataset.json` manifest, or
    MARKER."""
    folder = Path(folder)
    return any((folder / name).is_file() for name in (".done/config.json", "dataset.json",
                                                       MARKER))


def mark_output(folder: Path, command: str) -> None:
    """Leave MARKER in an output folder that has no dataset.json."""
    (Path(folder) / MARKER).write_text(f"written by datagen {command}\n", encoding="utf-8")


def check_spares_inputs(out: Path, inputs: Iterable[Path | None], replace: bool = False,
                        what: str = "--out") -> None:
    """The rule of every command that writes a folder, and of --overwrite: `out` is never
    one of the paths the run reads (`inputs`: files and folders: a source dataset, --models,
    --specs, --init, --textures, --backgrounds, configs, templates, predictions, the files
    read from them) nor a folder that holds one; with `replace` (it is emptied or swapped),
    a non-empty `out` inside an input folder is refused too unless it is a datagen output,
    and so is an `out` that a link inside an input folder points into (the file read through
    it would be deleted). Both sides are compared as spelled and with links resolved
    (path_forms)."""
    from datagen.errors import InputError

    outs = path_forms(out)
    folders = []
    for inp in inputs:
        if inp is None:
            continue
        forms = path_forms(inp)
        if any(i == o or i.is_relative_to(o) for i in forms for o in outs):
            raise InputError(f"{what} would hold the input {inp}: choose a folder outside it",
                             out)
        if Path(inp).is_dir():
            folders.append((inp, forms))
    target = Path(out)
    if not replace or not target.is_dir() or target.is_symlink() or not any(target.iterdir()):
        return
    for inp, _ in folders:  # what is read through a link: the files it points to
        link = _link_into(Path(inp), outs)
        if link is not None:
            raise InputError(f"{what} would hold the input {link.resolve()} (the link {link} "
                             "points there): choose a folder outside it", out)
    if is_datagen_output(target):
        return
    for inp, forms in folders:
        if any(o.is_relative_to(i) for i in forms for o in outs):
            raise InputError(f"{what} is inside the input folder {inp} and is not a datagen "
                             "output: --overwrite would delete what it holds; choose a folder "
                             "outside it", out)


def _link_into(folder: Path, outs: tuple[Path, ...]) -> Path | None:
    """The first link under `folder` (links to folders followed, each folder once; `outs`
    not entered) that points to one of `outs` or into one, else None. Entries are listed
    without a stat each (scandir), so a large dataset costs about a second."""
    seen: set[Path] = set()
    stack = [folder]
    while stack:
        d = stack.pop()
        try:
            real = d.resolve()
            entries = list(os.scandir(d))
        except (OSError, RuntimeError):  # unreadable, or a loop of links (reads nothing)
            continue
        if real in seen or any(real.is_relative_to(o) for o in outs):
            continue
        seen.add(real)
        for e in entries:
            if e.is_symlink():
                try:
                    t = Path(e.path).resolve()
                except RuntimeError:  # a loop of links
                    continue
                if any(t.is_relative_to(o) for o in outs):
                    return Path(e.path)
                if t.is_dir():
                    stack.append(Path(e.path))
            elif e.is_dir(follow_symlinks=False):
                stack.append(Path(e.path))
    return None


def check_output_folder(out: Path, inputs: Iterable[Path | None] = (),
                        datasets: Iterable[Path | None] = (), replace: bool = False) -> None:
    """Refuse an --out that cannot be a dataset folder: an existing file, a dangling link, an
    input itself or a folder holding one (`inputs`: files or folders read; the rule of
    check_spares_inputs, `replace` for --overwrite), or a folder inside a dataset that is
    read (`datasets`)."""
    from datagen.errors import InputError

    out = Path(out)
    if out.name == "..":  # (`a/run/..` would replace `a` and the run inside it)
        raise InputError("--out ends in '..': name the folder itself", out)
    if out.is_symlink() and not out.exists():
        raise InputError("--out is a link to nothing", out)
    if out.exists() and not out.is_dir():
        raise InputError("--out is a file, not a folder", out)
    datasets = [d for d in datasets if d is not None]
    check_spares_inputs(out, (*inputs, *datasets), replace)
    outs = path_forms(out)
    for ds in datasets:
        if any(o.is_relative_to(d) for d in path_forms(ds) for o in outs):
            raise InputError(f"--out is inside the dataset {ds}: choose a folder outside it",
                             out)


def check_output_file(out: Path, inputs: tuple[Path | None, ...] = (),
                      datasets: tuple[Path | None, ...] = (), what: str = "--out") -> None:
    """Refuse a file to write that cannot be one: an existing folder, a path under a file,
    an input itself (`inputs`: files read), or a file inside a dataset that is read
    (`datasets`: folders, or files whose folder is the dataset). Checked before any work."""
    from datagen.errors import InputError

    out = Path(out)
    if out.is_dir():
        raise InputError(f"{what} is a folder; give the name of a file to write", out)
    for parent in out.parents:
        if parent.exists() or parent.is_symlink():
            if not parent.is_dir():
                raise InputError(f"{what}: {parent} is a file, not a folder", out)
            break
    outs = path_forms(out)
    for inp in inputs:
        if inp is not None and any(o == i for o in outs for i in path_forms(inp)):
            raise InputError(f"{what} would overwrite the input {inp}", out)
    for ds in datasets:
        if ds is not None and any(o.is_relative_to(d) for o in outs for d in path_forms(ds)):
            raise InputError(f"{what} is inside the dataset {ds}: write it outside", out)


def check_replaceable(out: Path) -> None:
    """--overwrite: refuse the folders no one means to replace (the filesystem root, the
    home folder, the working folder or one above it), and a non-empty folder that datagen
    did not write: only a datagen output (is_datagen_output), a folder inside
    one (refer's refer/ and xyz/) or an empty folder is replaced. (A real dataset named as
    --out by mistake was deleted: `sample-dataset DATASET --overwrite`.) An `out` that is a
    link is replaced as a link; what it points to is kept, so it is not looked into."""
    from datagen.errors import InputError

    o = Path(out).resolve()
    cwd, home = Path.cwd().resolve(), Path.home().resolve()
    if o == Path(o.anchor) or o == home or cwd.is_relative_to(o):
        raise InputError("--overwrite refuses to delete the root, home or working folder "
                         "(or one above it): name the dataset folder itself", out)
    given = Path(out)
    if given.is_symlink() or not given.is_dir() or not any(given.iterdir()):
        return
    real = given.resolve()  # what is emptied (`a/run/..` is `a`, not a folder inside run)
    if is_datagen_output(real) or is_datagen_output(real.parent):
        return
    raise InputError("--overwrite replaces only a folder datagen wrote (.done/config.json, "
                     f"dataset.json or {MARKER} in it; sample-dataset, sample-capture, report "
                     f"and templates folders of earlier versions have no {MARKER}), and this "
                     "one holds other files: delete it yourself if it is to go, or choose "
                     "another --out", out)


def check_writable(out: Path, what: str = "--out") -> None:
    """Refuse, before any work, an output that cannot be written: a small file is written
    (and synced) in the nearest existing folder of `out` (itself, or the folder it will be
    made in) and removed again; a read-only, forbidden or full disk is told in one line."""
    from datagen.errors import InputError

    folder = Path(os.path.abspath(out))
    if not folder.is_dir():
        folder = folder.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:
        fd, tmp = tempfile.mkstemp(prefix=f"{TMP_PREFIX}probe-", dir=folder)
    except OSError as e:
        raise InputError(f"{what} cannot be written ({folder}: {e.strerror})", out) from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(b"\0" * 65536)
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        raise InputError(f"{what} cannot be written ({folder}: {e.strerror})", out) from None
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


class staged_folder:  # noqa: N801 - used as a context manager, like tempfile's
    """Write a whole output folder next to `out` and move it into place at the end, so a
    failure leaves nothing at `out`: `with staged_folder(out) as tmp: write under tmp`.
    `out` must not exist or be an empty folder, unless `replace`: then whatever is at `out`
    (a folder, a file, a link) is swapped for the new folder only once it is complete.
    Without `replace`, an `out` that is a link to an empty folder is written in that folder
    (the link stays). Staging folders that a killed run left beside `out` are removed on the
    next run. `overwrite`: the command has --overwrite (a refusal offers it)."""

    def __init__(self, out: Path, replace: bool = False, overwrite: bool = True) -> None:
        from datagen.errors import InputError

        self.out, self.replace = Path(out), replace
        if replace:
            check_replaceable(self.out)
        else:
            if self.out.is_symlink() and not self.out.exists():
                raise InputError("output folder is a link to nothing", self.out)
            if self.out.exists() and (not self.out.is_dir() or any(self.out.iterdir())):
                offer = "pass --overwrite to replace it, or " if overwrite else ""
                raise InputError(f"output folder is not empty; {offer}choose another --out",
                                 self.out)
            if self.out.is_symlink():  # staged beside the folder it points to, swapped there
                self.out = self.out.resolve()
        check_writable(self.out.parent, "the output folder")

    def __enter__(self) -> Path:
        self.out.parent.mkdir(parents=True, exist_ok=True)
        _remove_stale_staging(self.out)
        self.tmp = Path(tempfile.mkdtemp(prefix=f"{_staging_stem(self.out)}-pid{os.getpid()}-",
                                         dir=self.out.parent))
        os.chmod(self.tmp, 0o777 & ~umask())
        return self.tmp

    def __exit__(self, kind: type | None, *rest: object) -> None:
        import errno
        import shutil

        from datagen.errors import InputError

        if kind is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            return
        old = None
        if self.replace and (self.out.is_symlink() or self.out.exists()):
            if self.out.is_symlink() or not self.out.is_dir():
                self.out.unlink()  # the link itself, never what it points to
            else:
                old = Path(tempfile.mkdtemp(prefix=f"{_staging_stem(self.out)}-pid"
                                                   f"{os.getpid()}-old", dir=self.out.parent))
                os.replace(self.out, old / "x")
        elif self.out.is_dir():
            try:
                self.out.rmdir()  # empty, checked above
            except OSError:
                pass
        try:
            os.replace(self.tmp, self.out)
        except OSError as e:
            shutil.rmtree(self.tmp, ignore_errors=True)
            if old is not None:
                os.replace(old / "x", self.out)
                old.rmdir()
            if e.errno in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR, errno.EISDIR):
                raise InputError("another run wrote this output folder meanwhile: nothing "
                                 "of this run was kept", self.out) from None
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def _staging_stem(out: Path) -> str:
    """The start of a staging folder's name beside `out`: TMP_PREFIX and `out`'s name, cut
    to 120 bytes (a name near the 255 bytes a file name may have overflowed with the
    suffix: `File name too long`)."""
    name = out.name.encode()[:120].decode(errors="ignore")
    return f"{TMP_PREFIX}{name}"


def _remove_stale_staging(out: Path) -> None:
    """Remove `.tmp-NAME-pidPID-*` folders beside `out` whose process is gone (a run killed
    with SIGKILL cannot clean up after itself)."""
    import re
    import shutil

    stem = _staging_stem(out)
    pattern = re.compile(re.escape(f"{stem}-pid") + r"(\d+)-(old)?[a-z0-9_]+")
    for p in out.parent.glob(f"{glob_escape(stem)}-pid*"):
        m = pattern.fullmatch(p.name)
        if m is None or not p.is_dir() or p.is_symlink():
            continue
        try:
            os.kill(int(m.group(1)), 0)
        except ProcessLookupError:
            shutil.rmtree(p, ignore_errors=True)
        except (PermissionError, OverflowError):
            pass  # another user's live process, or not a pid
