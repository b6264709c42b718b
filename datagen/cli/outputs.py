"""The commands that look at an output: show, report, validate."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from datagen.cli.core import (
    command,
    say,
)


@command()
def show(
    dataset: Annotated[Path, typer.Argument(help="A datagen output folder.")],
    out: Annotated[Path, typer.Option("--out", help="PNG file to write.")],
    image: Annotated[int | None, typer.Option(help="COCO image id.",
                                              show_default="the first")] = None,
    view: Annotated[Literal["objects", "parts", "affordances"], typer.Option(
        help="Which COCO file: colours by object class, part or affordance.")] = "objects",
    poses: Annotated[bool, typer.Option("--poses", help="Draw object (objects view) or part "
                                        "(parts view) frames: x red, y green, z blue.")] =
        False,
) -> None:
    """Draw one image of an output: masks coloured by class with a legend, boxes, poses."""
    from datagen.jobs.show import write_show

    say.print(f"wrote {write_show(dataset, out, image, view, poses)}")


@command()
def report(
    dataset: Annotated[Path, typer.Argument(help="A datagen output folder.")],
    out: Annotated[Path, typer.Option("--out", help="Folder to write index.html and its "
                                      "figures in (new or empty).")],
) -> None:
    """A static HTML dataset card: counts, visibility and size histograms, camera coverage,
    a contact sheet and the manifest."""
    from datagen.jobs.report import build_report

    say.print(f"wrote {build_report(dataset, out)}")


@command()
def validate(
    dataset: Annotated[Path, typer.Argument(help="A datagen output folder.")],
) -> None:
    """Check every invariant of an output folder; exit 1 and list failures if any."""
    from datagen.jobs.validate import validate as run_validate

    rep = run_validate(dataset)
    fails = rep.summary()
    if fails:
        for f in fails:
            say.print(f"FAIL {f}", markup=False)
        say.print(f"{dataset}: {len(rep.failures)} of {rep.checked} checks failed",
                  markup=False)
        raise typer.Exit(1)
    say.print(f"{dataset}: all {rep.checked} checks passed", markup=False)


