"""The commands that write datasets from real data or meshes: transmixup, templates,
parts-from-poses, label-icp, sample-dataset (the synthetic scenes, demo and render, are in
cli/synthetic.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import typer

from datagen.cli.core import (
    BackendOpt,
    ContiguousIds,
    MaskFormatOpt,
    Models,
    Overwrite,
    RayAddress,
    Renderer,
    Resume,
    Seed,
    Workers,
    _backend,
    _list,
    _numbers,
    command,
    err,
    recorded_command,
    refuse_empty,
    say,
)


@command()
def transmixup(
    ctx: typer.Context,
    coco_json: Annotated[Path, typer.Argument(help="A COCO instance file (the annotated "
                                              "real images).")],
    images_root: Annotated[Path | None, typer.Option(help="Where file_names are relative to "
                                                     "(default: the JSON's folder).")] = None,
    shots: Annotated[int, typer.Option(help="Annotated images to use.", min=1)] = 10,
    num_images: Annotated[int, typer.Option(help="Images to make.", min=1)] = 100,
    max_pastes: Annotated[int, typer.Option(help="K ~ U{1..max} pastes per image.", min=1)] = 5,
    alpha: Annotated[str, typer.Option(help="Blend weight range lo,hi.")] = "0.5,0.75",
    rotate: Annotated[float, typer.Option(help="Rotation range ± degrees.", min=0)] = 180.0,
    scale: Annotated[str, typer.Option(help="Scale range lo,hi.")] = "0.6,1.0",
    shear: Annotated[float, typer.Option(help="Shear range ± degrees.", min=0)] = 10.0,
    region: Annotated[str, typer.Option(help="Where paste centres go: bin, image or "
                                        "x,y,w,h.")] = "bin",
    occlusion: Annotated[Literal["subtract", "keep"], typer.Option(
        help="subtract: pastes occlude earlier masks; keep: masks stay whole.")] = "subtract",
    min_visible: Annotated[float, typer.Option(help="Drop instances with less of their area "
                                               "visible.", min=0, max=1)] = 0.2,
    seed: Seed = 0,
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path(
        "outputs/transmixup"),
    workers: Workers = 1,
    resume: Resume = False,
    overwrite: Overwrite = False,
    backend: BackendOpt = "local",
    ray_address: RayAddress = "",
    image_format: Annotated[Literal["jpg", "png"], typer.Option(help="Output images.")] =
        "jpg",
) -> None:
    """Few-shot instance data by alpha-blended copy-paste (TrInSeg's TransMixup)."""
    from datagen.jobs.transmixup import run_transmixup
    from datagen.transmixup.mix import MixConfig

    cfg = MixConfig(coco=str(coco_json.resolve()),
                    images_root=str(images_root.resolve()) if images_root else "",
                    shots=shots, num_images=num_images, max_pastes=max_pastes,
                    alpha=_numbers(alpha, "--alpha", 2, "two numbers, e.g. 0.5,0.75"),
                    rotate_deg=rotate,
                    scale=_numbers(scale, "--scale", 2, "two numbers, e.g. 0.6,1.0"),
                    shear_deg=shear, region=region, occlusion=occlusion,
                    min_visible=min_visible, image_format=image_format)
    man = run_transmixup(cfg, out, seed, resume=resume, overwrite=overwrite,
                         command=recorded_command(ctx),
                         backend=_backend(backend, workers, ray_address))
    c = man["counts"]
    say.print(f"wrote {out}: {c['images']} images, {c['annotations']} instances "
              f"({c['pasted']} pasted) from {len(man['shots'])} shots "
              f"({man['run']['items_per_s']} images/s)")


@command()
def templates(
    coco_json: Annotated[Path, typer.Argument(help="A COCO instance file.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder.")],
    shots: Annotated[int, typer.Option(help="Annotated images to use.", min=1)] = 10,
    images_root: Annotated[Path | None, typer.Option(help="Where file_names are relative "
                                                     "to.")] = None,
    seed: Annotated[int, typer.Option(help="Random seed (shot choice).", min=0)] = 0,
    overwrite: Overwrite = False,
) -> None:
    """Per-category templates: isolated instance patches (RGBA) and masks, centred."""
    from datagen.jobs.templates import write_templates

    man = write_templates(coco_json, out, shots, seed, images_root, overwrite)
    n, k = len(man["templates"]), len(man["categories"])
    say.print(f"wrote {out}: {n} template{'s' if n != 1 else ''} of {k} "
              f"categor{'ies' if k != 1 else 'y'}")


@command(name="parts-from-poses")
def parts_from_poses(
    ctx: typer.Context,
    dataset: Annotated[Path, typer.Argument(help="A YCB-Video or BOP dataset folder.")],
    specs: Annotated[Path | None, typer.Option(help="Folder of part specs (default: shipped "
                                               "part_specs/).")] = None,
    out: Annotated[Path | None, typer.Option("--out", help="Output folder (default: "
                                             "outputs/<dataset name>-parts).")] = None,
    layout: Annotated[Literal["auto", "ycbv", "bop"], typer.Option(
        help="Dataset layout.")] = "auto",
    split: Annotated[str, typer.Option(help="YCB-Video image set (image_sets/NAME.txt; "
                                       "default: every frame) or BOP split folder.")] = "",
    depth_test: Annotated[float, typer.Option("--depth-test", metavar="MM", min=0,
                                              help="Depth-test delta in mm (BOP rule).")] = 15.0,
    no_depth_test: Annotated[bool, typer.Option("--no-depth-test",
                                                help="Do not test against depth.")] = False,
    frames: Annotated[str, typer.Option(help="Frames: indices, a:b[:step] ranges or "
                                        "NNNN/NNNNNN keys, comma-separated.")] = "",
    id_map: Annotated[Path | None, typer.Option(help="BOP obj_id -> spec name YAML (default: "
                                                "shipped table, else spec ids).")] = None,
    ycbv_compat: Annotated[bool, typer.Option(
        "--ycbv-compat", help="Also write the YCB-Video extension files (-obj_part_label.png, "
        "-aff_label.png, -meta.mat).")] = False,
    workers: Workers = 1,
    resume: Resume = False,
    overwrite: Overwrite = False,
    backend: BackendOpt = "local",
    ray_address: RayAddress = "",
    mask_format: MaskFormatOpt = "rle",
    skip_bad: Annotated[bool, typer.Option("--skip-bad", help="Skip unusable frames (listed in "
                                           "dataset.json) instead of stopping.")] = False,
    labeler: Annotated[Literal["rays", "render"], typer.Option(
        help="rays: labels by ray casting (no renderer); render: pybullet.")] = "rays",
    renderer: Annotated[Renderer, typer.Option(help="pybullet renderer (--labeler "
                                               "render).")] = "auto",
    contiguous_ids: ContiguousIds = False,
) -> None:
    """Affordance masks and object-part 6-DoF poses from a dataset's object poses."""
    from datagen.jobs.parts_from_poses import PfpConfig, run_parts_from_poses
    from datagen.paths import specs_dir

    refuse_empty(ctx, split=split, frames=frames)
    target = out or Path("outputs") / f"{dataset.resolve().name}-parts"
    cfg = PfpConfig(dataset=str(dataset.resolve()), layout=layout, split=split,
                    specs=str((specs or specs_dir()).resolve()),
                    id_map=str(id_map.resolve()) if id_map else "", frames=frames,
                    depth_test_mm=None if no_depth_test else depth_test,
                    ycbv_compat=ycbv_compat, labeler=labeler, renderer=renderer,
                    contiguous_ids=contiguous_ids)
    manifest = run_parts_from_poses(cfg, target, resume=resume, overwrite=overwrite,
                                    mask_format=mask_format,
                                    skip_bad=skip_bad, command=recorded_command(ctx),
                                    backend=_backend(backend, workers, ray_address))
    sm, c = manifest["summary"], manifest["counts"]
    say.print(f"wrote {target}: {sm['frames_labelled']} frames labelled, "
              f"{sm['frames_skipped']} skipped, {c['visible_instances']} visible instances, "
              f"{sum(c['parts'].values())} part masks ({manifest['run']['items_per_s']} "
              "frames/s)")


@command(name="label-icp")
def label_icp(
    ctx: typer.Context,
    capture: Annotated[Path, typer.Argument(help="An RGB-D capture folder (rgb/, depth/, "
                                            "camera.json), a BOP scene folder or a "
                                            "YCB-Video video folder (data/NNNN).")],
    objects: Annotated[str, typer.Option(help="Comma-separated spec names of the objects "
                                         "in the scene.")] = "",
    models: Models = None,
    init: Annotated[Path | None, typer.Option(help="init.yaml: per object T_world_obj or "
                                              ">= 3 point pairs.")] = None,
    global_init: Annotated[bool, typer.Option("--global", help="Find each object --init "
                                              "does not name without a guess (FPFH + "
                                              "RANSAC); such a pose is written only when a "
                                              "second start confirms it or its confidence "
                                              "is >= 0.85.")] = False,
    specs: Annotated[Path | None, typer.Option(help="Folder of part specs.",
                                               show_default="shipped part_specs/")] = None,
    out: Annotated[Path | None, typer.Option(
        "--out", help="Output folder.",
        show_default="the capture's name + -icp, in outputs/")] = None,
    voxel: Annotated[float, typer.Option(help="TSDF voxel size in metres.", min=0.001,
                                         max=0.05)] = 0.004,
    per_frame: Annotated[bool, typer.Option("--per-frame", help="Polish each frame's pose "
                                            "on its own depth (bounded).")] = False,
    min_coverage: Annotated[float, typer.Option(help="Refuse fits whose visible surface "
                                                "coverage is lower.", min=0, max=1)] = 0.7,
    min_fitness: Annotated[float, typer.Option(help="Refuse fits whose ICP fitness is "
                                               "lower.", min=0, max=1)] = 0.3,
    max_free_space: Annotated[float, typer.Option(help="Refuse fits where the sensor saw "
                                                  "through more than this share of the "
                                                  "seen surface.", min=0, max=1)] = 0.2,
    min_silhouette: Annotated[float, typer.Option(help="Refuse fits whose silhouette lies "
                                                  "on depth edges for a lower share.",
                                                  min=0, max=1)] = 0.5,
    visib_delta: Annotated[float, typer.Option(metavar="MM", help="mask_visib by BOP's depth "
                                               "rule with this delta.", min=0.1)] = 15.0,
    bop_split: Annotated[str, typer.Option(help="BOP split folder.")] = "train",
    fuse_only: Annotated[bool, typer.Option("--fuse-only", help="Only fuse: write scene.ply "
                                            "and the trajectory (to pick init pairs on).")]
        = False,
    strict: Annotated[bool, typer.Option("--strict", help="All or nothing: one refused "
                                         "object refuses the run (exit 2, nothing written).")]
        = False,
    ignore_trajectory: Annotated[bool, typer.Option(
        "--ignore-trajectory", help="Estimate the camera trajectory even where the capture "
        "gives one (trajectory.txt, BOP cam_R_w2c, YCB-Video meta).")] = False,
    overwrite: Overwrite = False,
) -> None:
    """Object poses for a real RGB-D capture: fuse it, register each mesh by ICP, write a
    BOP dataset that parts-from-poses labels."""
    from datagen.jobs.label_icp import IcpConfig, run_label_icp

    target = out or Path("outputs") / f"{capture.resolve().name}-icp"
    cfg = IcpConfig(capture=str(capture.resolve()), objects=_list(objects),
                    specs=str(specs.resolve()) if specs else "",
                    models=[str(m.resolve()) for m in models or []],
                    init=str(init.resolve()) if init else "", global_init=global_init,
                    voxel=voxel, per_frame=per_frame, min_coverage=min_coverage,
                    min_fitness=min_fitness, max_free_space=max_free_space,
                    min_silhouette=min_silhouette, visib_delta_mm=visib_delta,
                    bop_split=bop_split, fuse_only=fuse_only, strict=strict, overwrite=overwrite,
                    ignore_trajectory=ignore_trajectory)
    man = run_label_icp(cfg, target, command=recorded_command(ctx))
    if fuse_only:
        say.print(f"wrote {target}: scene.ply fused from {man['capture']['frames']} frames "
                  f"(trajectory {man['trajectory']['source']})")
        return
    for r in man["refused"]:
        err.print(f"refused {r['name']!r}: {r['reason']}; left out of scene_gt.json",
                  markup=False, highlight=False)
    say.print(_quality_table(man))
    refused = f"; refused: {', '.join(r['name'] for r in man['refused'])}" \
        if man["refused"] else ""
    say.print(f"wrote {target}: {len(man['objects'])} objects in {man['capture']['frames']} "
              f"frames (trajectory {man['trajectory']['source']}{refused})")


def _quality_table(man: dict):  # noqa: ANN202 - rich Table
    """One row per object, written or refused: what verified its pose."""
    from rich.table import Table

    t = Table(title="label-icp: pose quality (confidence = coverage x (1 - free) x edges)",
              box=None, pad_edge=False)
    t.add_column("object", no_wrap=True)
    for h in ("written", "conf", "cover", "free", "edges", "colour", "fit", "rmse mm"):
        t.add_column(h, justify="right", no_wrap=True)

    def f(v: object) -> str:
        return "-" if v is None else f"{v:.2f}"

    for name, o in man["objects"].items():
        t.add_row(name, "yes", f(o["confidence"]), f(o["coverage"]), f(o["free_space"]),
                  f(o["silhouette"]), f(o["colour"]), f(o["fitness"]), f(o["rmse_mm"]))
    for r in man["refused"]:
        t.add_row(r["name"], "refused", "-", f(r["coverage"]), f(r.get("free_space")),
                  f(r.get("silhouette")), "-", f(r["fitness"]), "-")
    return t


@command(name="sample-dataset")
def sample_dataset(
    ctx: typer.Context,
    out: Annotated[Path, typer.Argument(help="Folder to create.")],
    layout: Annotated[Literal["ycbv", "bop", "capture"], typer.Option(
        help="Dataset layout (capture: an RGB-D orbit for label-icp).")] = "ycbv",
    objects: Annotated[str, typer.Option(help="Comma-separated spec names.")] =
        "mallet,spatula,screwdriver",
    scenes: Annotated[int, typer.Option(help="Videos (YCB-Video) or scenes (BOP).",
                                        min=1)] = 2,
    frames: Annotated[int, typer.Option(help="Frames per scene (per capture with --layout "
                                        "capture).", min=1,
                                        show_default="3; 60 with --layout capture")] = 3,
    specs: Annotated[Path | None, typer.Option(help="Folder of part specs.")] = None,
    models: Models = None,
    seed: Seed = 0,
    overwrite: Overwrite = False,
) -> None:
    """Write a small YCB-Video- or BOP-layout dataset with known poses and an unmodelled
    occluder (to try parts-from-poses), or an RGB-D capture with its true poses (to try
    label-icp), rendered from meshes."""
    from datagen.jobs.sample_dataset import make_sample

    refuse_empty(ctx, objects=objects)
    source = ctx.get_parameter_source("frames")
    frames_given = source is not None and source.name != "DEFAULT"
    if layout == "capture":  # one scene: an orbit of `frames` views (60 unless given)
        from datagen.jobs.sample_capture import make_capture

        n = frames if frames_given else 60
        make_capture(out, _list(objects), n, seed, models_dirs=models or [], specs=specs,
                     overwrite=overwrite)
        say.print(f"wrote {out} (capture layout, {n} frames; truth.json holds the poses)")
        return
    make_sample(out, layout, _list(objects), scenes, frames, seed, specs=specs,
                models_dirs=models or [], overwrite=overwrite)
    say.print(f"wrote {out} ({layout} layout, {scenes * frames} frames)")


