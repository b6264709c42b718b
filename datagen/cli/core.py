"""What every command shares: the typer app and its groups, `command()` (the one error
handler: `InputError` / pydantic `ValidationError` -> one line on stderr, exit code 2), the
consoles, the recorded command line, and the options and parsers several commands use."""

from __future__ import annotations

import errno
import functools
import inspect
import logging
import shlex
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal

import typer
from rich.console import Console
from rich.logging import RichHandler
from rich.markup import escape

import datagen
from datagen.errors import InputError, RunComplete, validation_line

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Training data for robot perception: object and affordance masks, "
                       "object and part 6-DoF poses, in COCO and BOP form.")
specs_app = typer.Typer(no_args_is_help=True, help="Check, preview and export part specs.")
app.add_typer(specs_app, name="specs", help="Check, preview and export part specs.")
eval_app = typer.Typer(no_args_is_help=True, help="Score predictions against our labels.")
app.add_typer(eval_app, name="eval", help="Score pose or mask predictions against ground "
              "truth (ADD, ADD-S, AUC; F-measure, IoU, AP).")
#: logs and errors (stderr), results (stdout); neither hard-wraps lines when piped
err = Console(stderr=True, soft_wrap=True)
say = Console(soft_wrap=True, highlight=False, markup=False)
MaskFormat = Literal["rle", "polygon"]
Renderer = Literal["auto", "egl", "tiny"]
#: parameters that change how a run executes, not what it produces: left out of the recorded
#: command line, so the output does not depend on them
EXECUTION_PARAMS = ("workers", "resume", "backend", "ray_address", "verbose", "overwrite")


#: OSError numbers that are the disk's state (full, read-only, no permission, quota), told
#: in one line rather than a traceback
DISK_ERRORS = frozenset({errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT})


def command(group: typer.Typer = app, name: str | None = None, **settings: Any) -> Callable:
    """Register `f` as a command of `group`, with the one error handler of the CLI and a
    `--verbose/-v` option of its own (so `-v` works after the command's name too)."""
    def register(f: Callable) -> Callable:
        @functools.wraps(f)
        def run(*args: Any, **kwargs: Any) -> Any:
            from pydantic import ValidationError

            if kwargs.pop("verbose", False):
                logging.getLogger().setLevel(logging.DEBUG)
            for name, vals in kwargs.items():  # every path, argument or option
                for v in vals if isinstance(vals, (list, tuple)) else [vals]:
                    if isinstance(v, Path):
                        _check_path(v, name in inputs or name == "models", name == "models")
            try:
                from datagen.paths import cache_dir

                cache_dir()  # a DATAGEN_CACHE that is a file: refused before any work
                return f(*args, **kwargs)
            except ValidationError as e:
                raise _fail(InputError(_option_line(e, sig))) from None
            except InputError as e:
                raise _fail(e) from None
            except RunComplete as e:  # the same command over its finished run
                say.print(str(e))
                return None
            except OSError as e:
                if _interrupted(e):
                    raise _abort(kwargs.get("out")) from None
                if e.errno not in DISK_ERRORS:
                    raise
                # a full, read-only or forbidden disk is the machine's state, not a bug
                where = e.filename if e.filename is not None else None
                raise _fail(InputError(f"cannot write: {e.strerror}", where)) from None
            except KeyboardInterrupt:  # Ctrl-C: one line saying what is left and what next
                raise _abort(kwargs.get("out")) from None
            except Exception as e:  # a library's error raised while it handled a Ctrl-C
                if not _interrupted(e):
                    raise
                raise _abort(kwargs.get("out")) from None

        def _abort(out: object) -> typer.Exit:
            """The Ctrl-C line (a run stopped before making --out kept nothing), code 130."""
            kept = resumable and not (isinstance(out, Path) and not out.exists())
            err.print(_aborted(kept), markup=False, highlight=False, soft_wrap=True)
            return typer.Exit(130)

        # the annotations resolved (this module defers them), so typer sees every
        # typer.Option inside Annotated, its help included
        hints = typing.get_type_hints(f, include_extras=True)
        for h in hints.values():
            for m in typing.get_args(h)[1:] if typing.get_origin(h) is Annotated else ():
                _escape_help(m)
                _refuse_empty_paths(typing.get_args(h)[0], m)
        sig = inspect.signature(f)
        #: positional Path arguments are inputs (`out`, a folder to create, is not)
        inputs = [n for n, h in hints.items() if n != "out" and _is_path_argument(h)]
        resumable = "resume" in hints  # a run of items, kept as they finish
        sig = sig.replace(parameters=[q.replace(annotation=hints.get(q.name, q.annotation))
                                      for q in sig.parameters.values()])
        verbose = inspect.Parameter("verbose", inspect.Parameter.KEYWORD_ONLY, default=False,
                                    annotation=Annotated[bool, typer.Option(
                                        "--verbose", "-v", help="More log output.")])
        run.__signature__ = sig.replace(  # type: ignore[attr-defined]
            parameters=[*sig.parameters.values(), verbose])
        # typer reads the hints again: the resolved ones (with the escaped texts), not the
        # deferred strings functools.wraps copied, which it would evaluate anew
        run.__annotations__ = {**hints, "verbose": verbose.annotation}
        if f.__doc__ and "help" not in settings:  # lines joined: typer's rich help keeps
            settings["help"] = _one_line_paragraphs(f.__doc__)  # a docstring's breaks
        for key in ("help", "epilog"):
            if isinstance(settings.get(key), str):
                settings[key] = escape(settings[key])
        return group.command(name, **settings)(run)

    return register


#: the option infos whose texts are escaped already (module-level aliases such as `Workers`
#: are shared by many commands)
_ESCAPED: set[int] = set()


def _escape_help(info: object) -> None:
    """Typer's help is rich markup: a `[cycles]` in a text would be read as a style tag and
    vanish. None of our texts means markup, so each is shown as written."""
    if not isinstance(info, typer.models.ParameterInfo) or id(info) in _ESCAPED:
        return
    _ESCAPED.add(id(info))
    if isinstance(info.help, str):
        info.help = escape(info.help)
    if isinstance(info.show_default, str):
        info.show_default = escape(info.show_default)


def _path(value: str) -> Path:
    """A path of the command line: "" is refused (as a Path it would be `.`, the working
    folder: `--textures ""` read every image under it)."""
    if not value:
        raise typer.BadParameter("an empty path: name a file or folder")
    return Path(value)


def _refuse_empty_paths(hint: Any, info: object) -> None:
    """Path, `Path | None` and `list[Path]` parameters are parsed by `_path`."""
    if not isinstance(info, typer.models.ParameterInfo) or info.parser is not None:
        return
    types = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    if all(t is Path or typing.get_args(t) == (Path,) for t in types):
        info.parser = _path


def _option_line(e: Exception, sig: inspect.Signature) -> str:
    """validation_line, the key named as the command's option when a config field is one
    (`alpha.0: ...` of transmixup's config is `--alpha: ...`; `shear_deg` is `--shear`)."""
    line = validation_line(e)
    loc = e.errors()[0]["loc"]  # type: ignore[attr-defined]
    if not loc or not isinstance(loc[0], str):
        return line
    key = ".".join(str(x) for x in loc)
    for name in (loc[0], loc[0].removesuffix("_deg")):
        p = sig.parameters.get(name)
        if p is not None and line.startswith(f"{key}:"):
            return f"--{name.replace('_', '-')}{line[len(key):]}"
    return line


def _interrupted(e: BaseException) -> bool:
    """An error raised while a KeyboardInterrupt was being handled (pycocotools' decoding
    turned one into `TypeError: __array__() got an unexpected keyword argument 'copy'`)."""
    seen: set[int] = set()
    cause: BaseException | None = e
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, KeyboardInterrupt):
            return True
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    return False


def _aborted(resumable: bool) -> str:
    if resumable:
        return ("aborted: the finished items are kept in --out; run the same command again "
                "with --resume to continue where it stopped")
    return "aborted: nothing was written (a partial output is never left behind)"


def _one_line_paragraphs(doc: str) -> str:
    return "\n\n".join(" ".join(p.split()) for p in inspect.cleandoc(doc).split("\n\n"))


def _display_type(self: Any, ctx: Any) -> str | None:
    """The type column of the help: nothing for a flag (typer 0.29 writes `<bool>`), a
    repeatable option as `<path>...` rather than `<list[Path]>`."""
    if self.metavar is not None:
        return self.metavar
    if getattr(self, "is_flag", False):
        return None
    label = _typer_display_type(self, ctx) if _typer_display_type is not None else None
    if label is not None and label.startswith("<list[") and label.endswith("]>"):
        return f"<{label[6:-2].lower()}>..."
    return _path_label(label)


def _path_label(label: str | None) -> str | None:
    """A Path parsed by `_path` is labelled `<Path>` by typer; `<path>` as typer's own."""
    return "<path>" if label == "<Path>" else label


#: typer 0.29's type column (earlier typers have none to replace)
_typer_display_type = getattr(typer.core.TyperOption, "display_type_rich", None)
if _typer_display_type is not None:
    typer.core.TyperOption.display_type_rich = _display_type  # type: ignore[method-assign]
_typer_argument_type = getattr(typer.core.TyperArgument, "display_type_rich", None)
if _typer_argument_type is not None:
    def _argument_type(self: Any, ctx: Any, _own: Callable = _typer_argument_type) -> Any:  # noqa: ANN401
        """An argument's type column, Paths as `<path>` (`_path_label`)."""
        return _path_label(_own(self, ctx))

    typer.core.TyperArgument.display_type_rich = _argument_type  # type: ignore[method-assign]


def _check_path(v: Path, needed: bool, folder: bool) -> None:
    """A path of the command line, before any work: one that cannot be looked at (a name
    too long, a loop of links), and an input (`needed`: a positional path, --models) that
    is not there (a mistyped path: refused before the job's imports load); --models
    (`folder`) names folders of meshes: a typo would silently leave the shipped ones."""
    try:
        there = v.exists()
        link = v.is_symlink()
    except OSError as e:
        raise _fail(InputError(f"cannot be used as a path: {e.strerror}", v)) from None
    if link and not there:
        try:
            v.resolve()
        except RuntimeError:  # (a dangling link is told where it is used)
            raise _fail(InputError("a loop of links (it leads back to itself)", v)) from None
    if needed and not (there or link):
        raise _fail(InputError("not found", v))
    if folder and there and not v.is_dir():
        raise _fail(InputError("is a file: --models names folders of meshes", v))


def _is_path_argument(hint: Any) -> bool:
    if typing.get_origin(hint) is not Annotated:
        return False
    base, *meta = typing.get_args(hint)
    if not any(isinstance(m, typer.models.ArgumentInfo) for m in meta):
        return False
    types = typing.get_args(base) or (base,)
    return any(t is Path or typing.get_args(t) == (Path,) for t in types)


def _fail(e: InputError) -> typer.Exit:
    err.print(f"error: {e.line()}", markup=False, highlight=False, soft_wrap=True)
    return typer.Exit(2)


def recorded_command(ctx: typer.Context) -> str:
    """The command line as the outputs record it, normalised from what was parsed (not
    argv): the command, then every argument and option that is not at its default, in the
    command's own order and long spelling, without the execution-only ones. So `-j 2` and
    `--workers 2`, or a reordered line, record the same text."""
    names = []
    c: Any = ctx
    while c is not None and c.parent is not None:
        names.append(c.info_name or "")
        c = c.parent
    out = ["datagen", *reversed(names)]
    for p in ctx.command.params:
        name = p.name or ""
        source = ctx.get_parameter_source(name)
        if name in EXECUTION_PARAMS or source is None or source.name == "DEFAULT":
            continue
        value = ctx.params[name]
        if p.param_type_name == "argument":
            out.append(str(value))
            continue
        long = next((o for o in p.opts if o.startswith("--")), p.opts[0])
        flag, secondary = getattr(p, "is_flag", False), getattr(p, "secondary_opts", [])
        if flag and secondary:
            out.append(long if value else secondary[0])
        elif flag:
            out.append(long)
        elif isinstance(value, (list, tuple)):
            for v in value:
                out += [long, str(v)]
        else:
            out += [long, str(value)]
    return shlex.join(out)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"datagen {datagen.__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Show the version and exit.")] = False,
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="More log output.")] = False,
) -> None:
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, format="%(message)s",
                        handlers=[RichHandler(console=err, show_time=False, show_path=False)])


# -- options shared by the dataset commands ----------------------------------------------------
MaskFormatOpt = Annotated[MaskFormat, typer.Option("--mask-format",
                                                  help="COCO segmentation format.")]
Seed = Annotated[int, typer.Option(help="Dataset seed (0 or more): the same seed, the same "
                                   "files.", min=0)]
#: worker processes of one run at most (each holds a renderer and models: a machine runs
#: out of memory long before)
MAX_WORKERS = 1024
Workers = Annotated[int, typer.Option("--workers", "-j", help="Worker processes (local) or "
                                      "CPUs of a local Ray.", min=1, max=MAX_WORKERS)]
Resume = Annotated[bool, typer.Option("--resume", help="Continue a killed run in --out (any "
                                      "backend).")]
Overwrite = Annotated[bool, typer.Option("--overwrite", help="Replace what --out holds: "
                                         "an output datagen wrote (never a folder of other "
                                         "files, nor one holding an input).")]
BackendOpt = Annotated[Literal["local", "ray"], typer.Option(
    "--backend", help="Where items run: local processes, or Ray (docs/scaling.md).")]
RayAddress = Annotated[str, typer.Option("--ray-address", help="Ray cluster to join (e.g. "
                                         "auto, ray://head:10001); default: a local Ray.")]
ContiguousIds = Annotated[bool, typer.Option(
    "--contiguous-ids", help="objects.json category ids 1..C (object_id keeps the spec id).")]
Models = Annotated[list[Path] | None, typer.Option("--models", help="Extra folder to find "
                                                   "meshes in (repeatable).")]


def _backend(name: str, workers: int, address: str):  # noqa: ANN202 - run.Backend
    from datagen.run.runner import make_backend

    return make_backend(name, workers, address or None)


def _list(text: str) -> list[str]:
    return [t for t in text.split(",") if t]


def refuse_empty(ctx: typer.Context, **values: str) -> None:
    """List options given on the command line that name nothing (`--frames ""`, `--objects
    ,`): refused, not read as the default they would equal (all)."""
    for name, value in values.items():
        source = ctx.get_parameter_source(name)
        if source is not None and source.name != "DEFAULT" and not _list(value.strip()):
            opt = "--" + name.replace("_", "-")
            raise InputError(f"{opt} {value!r}: names nothing (leave {opt} out for its "
                             "default)")


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--resolution {text!r}: expected WxH, e.g. 640x480") from None
    if w <= 0 or h <= 0:
        raise InputError(f"--resolution {text!r}: width and height must be positive")
    return w, h


def _numbers(text: str, name: str, n: int, example: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.replace(",", " ").split())
    except ValueError:
        vals = ()
    if len(vals) != n:
        raise InputError(f"{name} {text!r}: expected {example}")
    return vals


def _say_refer(out: Path, man: dict) -> None:
    by = man["by_kind"]
    say.print(f"wrote {out}/refer: {man['refs']} object refs, {man['part_refs']} part refs ("
              + ", ".join(f"{k} {v['written']}" for k, v in by.items()) + "); dropped as "
              "ambiguous: " + ", ".join(f"{k} {v['dropped_ambiguous']}" for k, v in by.items()
                                         if k != "part"))
