"""`datagen specs check|preview|export`."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from datagen.cli.core import (
    Models,
    command,
    say,
    specs_app,
)


@command(specs_app, "check")
def specs_check(
    directory: Annotated[Path | None, typer.Argument(help="Folder of specs (default: shipped "
                                                          "part_specs/).")] = None,
    models: Models = None,
) -> None:
    """Validate every part spec; split the meshes that can be found into parts."""
    from datagen.jobs.specs import check_specs

    # piped or redirected: wide enough that no name is cut (rich assumes 80 columns there)
    console = Console() if sys.stdout.isatty() else Console(width=240)
    check_specs(directory, models or [], console)  # the table on stdout, a failure on stderr


@command(specs_app, "preview")
def specs_preview(
    spec: Annotated[Path, typer.Argument(help="A part spec YAML file.")],
    out: Annotated[Path, typer.Option("--out", help="PNG file to write.")],
    models: Models = None,
    size: Annotated[int, typer.Option(help="Pixels per view.", min=64)] = 400,
) -> None:
    """Render a spec's mesh from 4 views, coloured by part, with the part frames drawn."""
    from datagen.jobs.specs import write_preview
    from datagen.specs.load import load_object

    write_preview(load_object(spec, models or []), out, size)
    say.print(f"wrote {out}", markup=False)


@command(specs_app, "export")
def specs_export(
    specs: Annotated[list[Path], typer.Argument(help="Part spec YAML files.")],
    out: Annotated[Path, typer.Option("--out", help="Folder to write <object>/ folders in.")],
    models: Models = None,
) -> None:
    """Write each spec's parts as PLY files (object frame, metres) with a parts.json."""
    from datagen.jobs.specs import export_specs

    for p in export_specs(specs, models or [], out):
        typer.echo(str(p))


