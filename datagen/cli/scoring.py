"""The commands that describe or score a dataset: refer, eval poses, eval masks, filter."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from datagen.cli.core import (
    Overwrite,
    _list,
    _say_refer,
    command,
    eval_app,
    refuse_empty,
    say,
)
from datagen.errors import InputError


@command()
def refer(
    out: Annotated[Path, typer.Argument(help="A datagen output (render, demo, "
                                        "parts-from-poses, label-icp + parts-from-poses).")],
    templates: Annotated[Path | None, typer.Option(help="Sentence templates YAML.",
                                                   show_default="shipped")] = None,
    kinds: Annotated[str, typer.Option(
        help="Comma-separated expression kinds.",
        show_default="class, attribute, location, relation, part")] =
        "class,attribute,location,relation,part",
    per_object: Annotated[int, typer.Option(help="Expressions per target object.", min=1)] = 3,
    min_visible: Annotated[float, typer.Option(help="Objects less visible are never targets "
                                               "or anchors.", min=0, max=1)] = 0.3,
    xyz: Annotated[bool, typer.Option("--xyz", help="Also write xyz/NNNNNN.npy per view.")]
        = False,
    xyz_png: Annotated[bool, typer.Option("--xyz-png", help="With --xyz, also a 16-bit PNG "
                                          "per view (docs/formats.md).")] = False,
    seed: Annotated[int, typer.Option(help="Template choice and splits.", min=0)] = 0,
    formats: Annotated[str, typer.Option(help="refcoco (REFER layout) and/or ocid.")] =
        "refcoco,ocid",
    overwrite: Overwrite = False,
) -> None:
    """Referring expressions for every view, each verified to pick out exactly its target,
    in the REFER layout (refer.py, LAVT, CRIS) and OCID-Ref's; optionally xyz maps."""
    from datagen.jobs.refer import ReferConfig, run_refer

    man = run_refer(ReferConfig(out=str(out.resolve()), templates=str(templates or ""),
                                kinds=_list(kinds), per_object=per_object,
                                min_visible=min_visible, xyz=xyz or xyz_png,
                                xyz_png=xyz_png, seed=seed,
                                formats=_list(formats), overwrite=overwrite))
    _say_refer(out, man)


@command(eval_app, "poses")
def eval_poses(
    ctx: typer.Context,
    gt: Annotated[Path, typer.Argument(help="Ground truth: a YCB-Video or BOP tree, or a "
                                       "datagen output.")],
    pred: Annotated[Path, typer.Argument(help="Predictions: BOP results .csv, a .json list, "
                                         "or a folder of YCB-Video results .mat files.")],
    parts: Annotated[bool, typer.Option("--parts", help="Also score every part's pose.")]
        = False,
    symmetric: Annotated[str, typer.Option(help="Objects scored by ADD-S in add_or_adds: "
                                           "auto (spec symmetry), densefusion, bop, none or "
                                           "a comma-separated list.")] = "auto",
    split: Annotated[str, typer.Option(help="YCB-Video image set or BOP split folder.")] = "",
    specs: Annotated[Path | None, typer.Option(help="Folder of part specs.",
                                               show_default="shipped part_specs/")] = None,
    bop: Annotated[bool, typer.Option("--bop", help="Also BOP 2019's MSSD, MSPD and (with "
                                      "depth) VSD recalls.")] = False,
    out: Annotated[Path | None, typer.Option("--out", help="report.json to write.")] = None,
) -> None:
    """ADD, ADD-S, their AUC up to 10 cm and the share below 2 cm, per object (and part)."""
    from datagen.jobs.eval_poses import evaluate_poses, print_table, write_report

    refuse_empty(ctx, symmetric=symmetric, split=split)
    if out is not None:
        _check_report(out, gt, pred)
    report = evaluate_poses(gt, pred, parts=parts, symmetric=symmetric, split=split,
                            specs=specs, bop=bop)
    write_report(report, out)
    print_table(report["poses"], say)


def _check_report(out: Path, gt: Path, pred: Path) -> None:
    """--out of eval: a file to write, not an input, nor inside a dataset scored."""
    from datagen.outdir import check_output_file

    check_output_file(out, inputs=(gt, pred),
                      datasets=tuple(p for p in (gt, pred) if p.is_dir()))


@command(eval_app, "masks")
def eval_masks(
    gt: Annotated[Path, typer.Argument(help="Ground truth: a COCO file of ours, or a datagen "
                                       "output (with --view).")],
    pred: Annotated[Path, typer.Argument(help="A COCO results .json list, or a folder of "
                                         "label PNGs.")],
    view: Annotated[Literal["objects", "parts", "affordances"], typer.Option(
        help="The coco/ file of a datagen output to score against.")] = "objects",
    score_threshold: Annotated[float, typer.Option(help="Results below this score are left "
                                                   "out of the semantic maps and mIoU.",
                                                   min=0, max=1)] = 0.5,
    out: Annotated[Path | None, typer.Option("--out", help="report.json to write.")] = None,
) -> None:
    """Weighted F-measure, IoU and pixel accuracy per class; COCO AP and instance mIoU."""
    from datagen.jobs.eval_masks import evaluate_masks, print_masks
    from datagen.jobs.eval_poses import write_report

    if view not in ("objects", "parts", "affordances"):
        raise InputError(f"--view must be objects, parts or affordances, not {view!r}")
    if out is not None:
        _check_report(out, gt, pred)
    report = evaluate_masks(gt, pred, view, score_threshold)
    write_report(report, out)
    print_masks(report["masks"], say)


@command(name="filter")
def filter_cmd(
    pred: Annotated[Path, typer.Argument(help="Predicted instances: a COCO results .json "
                                         "list (RLE) or a COCO file.")],
    templates: Annotated[Path, typer.Option(help="A `datagen templates` output folder.")],
    out: Annotated[Path, typer.Option("--out", help="The filtered .json to write.")],
    threshold: Annotated[float, typer.Option(help="eta_c: keep when the template IoU >= it "
                                             "(--mode iou) or 1 - IoU <= it (distance).",
                                             min=0, max=1)] = 0.7,
    score_threshold: Annotated[float, typer.Option(help="eta_M: the detector score to pass.",
                                                   min=0, max=1)] = 0.5,
    mode: Annotated[str, typer.Option(help="How to read eta_c: iou or distance.")] = "iou",
    no_mirror: Annotated[bool, typer.Option("--no-mirror", help="Do not also try each "
                                            "template mirrored.")] = False,
    ids: Annotated[str | None, typer.Option(help="The predictions' category ids where the "
                                            "templates renumbered their COCO file's: source "
                                            "(the COCO file's) or templates (1..C).",
                                            show_default="by name, else refused")] = None,
) -> None:
    """TrInSeg's template filter: keep a predicted instance whose mask matches a template of
    its class after turning, scaling and mirroring, and whose score passes."""
    from datagen.jobs.filter_templates import filter_predictions
    from datagen.outdir import check_output_file

    report = out.with_name(out.stem + "_report.json")
    for path, what in ((out, "--out"), (report, f"the report beside --out ({report.name})")):
        check_output_file(path, inputs=(pred,), what=what, datasets=(
            templates,) if (templates / "templates.json").is_file() else ())
    r = filter_predictions(pred, templates, out, threshold, score_threshold, mode,
                           not no_mirror, ids)
    say.print(f"wrote {out}: kept {r['kept']} of {r['predictions']} predictions")
    say.print("| eta_c | " + " | ".join(r["kept_fraction_by_threshold"]["iou"]) + " |")
    say.print("|---" * (1 + len(r["kept_fraction_by_threshold"]["iou"])) + "|")
    for m, row in r["kept_fraction_by_threshold"].items():
        label = "IoU >= eta_c" if m == "iou" else "1 - IoU <= eta_c"
        say.print(f"| {label} | " + " | ".join(f"{v:.2f}" for v in row.values()) + " |")


