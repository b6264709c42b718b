"""The commands that look at an output: show, report, validate, bop-register."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from datagen.cli.core import (
    Overwrite,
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
    overwrite: Overwrite = False,
) -> None:
    """A static HTML dataset card: counts, visibility and size histograms, camera coverage,
    a contact sheet and the manifest."""
    from datagen.jobs.report import build_report

    say.print(f"wrote {build_report(dataset, out, overwrite)}")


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




@command(name="bop-register")
def bop_register(
    dataset: Annotated[Path, typer.Argument(help="A BOP tree of datagen (render, demo, "
                                            "label-icp output).")],
    toolkit: Annotated[Path, typer.Option(help="bop_toolkit: the checkout, or the "
                                          "bop_toolkit_lib folder of an install.")],
) -> None:
    """Register a BOP tree in bop_toolkit (its dataset_params.py) by the tree's folder name,
    so that bop_toolkit's own scripts (calc_gt_info, enumerate_test_targets, vis_poses,
    eval_bop19_pose) accept it: objects, symmetries, scenes and image size from the tree."""
    from datagen.io.bop_register import register, registration

    path = register(dataset, toolkit)
    reg = registration(dataset)
    say.print(f"registered {reg['name']!r} in {path}: objects {reg['obj_ids']}, split folders "
              f"{', '.join(f'{k} ({len(v)} scenes)' for k, v in reg['scenes'].items())}")
