"""Command-line interface. Each command: parse -> config -> one library call."""

from __future__ import annotations

import logging
import shlex
import sys
from pathlib import Path
from typing import Annotated, Literal

import typer
from rich.console import Console
from rich.logging import RichHandler

from datagen import __version__
from datagen.errors import InputError, validation_line

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Training data for robot perception: object and affordance masks, "
                       "object and part 6-DoF poses, in COCO and BOP form.")
specs_app = typer.Typer(no_args_is_help=True, help="Check and preview part specs.")
app.add_typer(specs_app, name="specs", help="Check and preview part specs.")
err = Console(stderr=True)
MaskFormat = Literal["rle", "polygon"]


def _fail(e: InputError) -> typer.Exit:
    err.print(f"error: {e.line()}", markup=False, highlight=False, soft_wrap=True)
    return typer.Exit(2)


def _command_line() -> str:
    return shlex.join(["datagen", *sys.argv[1:]])


def _canonical(cmd: str) -> str:
    """Command line without execution-only options, so it does not vary with --workers."""
    parts = shlex.split(cmd)
    out, skip = [], False
    for p in parts:
        if skip:
            skip = False
            continue
        if p in ("--workers", "-j"):
            skip = True
            continue
        if p.startswith("--workers=") or p == "--resume":
            continue
        out.append(p)
    return shlex.join(out)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"datagen {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Show the version and exit.")] = False,
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="More log output.")] = False,
) -> None:
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, format="%(message)s",
                        handlers=[RichHandler(console=err, show_time=False, show_path=False)])


@specs_app.command("check")
def specs_check(
    directory: Annotated[Path | None, typer.Argument(help="Folder of specs (default: shipped "
                                                          "part_specs/).")] = None,
    models: Annotated[list[Path] | None, typer.Option("--models", help="Extra folder to find "
                                                      "meshes in (repeatable).")] = None,
) -> None:
    """Validate every part spec; split the meshes that can be found into parts."""
    from datagen.specs.check import check_specs

    try:
        ok = check_specs(directory, models or [], Console())
    except InputError as e:
        raise _fail(e) from None
    raise typer.Exit(0 if ok else 2)


@specs_app.command("preview")
def specs_preview(
    spec: Annotated[Path, typer.Argument(help="A part spec YAML file.")],
    out: Annotated[Path, typer.Option("--out", help="PNG file to write.")],
    models: Annotated[list[Path] | None, typer.Option("--models", help="Extra folder to find "
                                                      "meshes in (repeatable).")] = None,
    size: Annotated[int, typer.Option(help="Pixels per view.", min=64)] = 400,
) -> None:
    """Render a spec's mesh from 4 views, coloured by part, with the part frames drawn."""
    from datagen.specs.load import load_object
    from datagen.specs.preview import write_preview

    try:
        model = load_object(spec, models or [])
    except InputError as e:
        raise _fail(e) from None
    write_preview(model, out, size)
    err.print(f"wrote {out}")


@app.command()
def demo(
    out: Annotated[Path, typer.Option("--out", help="Output dataset folder.")] = Path(
        "outputs/demo"),
    images: Annotated[int, typer.Option(help="Number of images.", min=1)] = 12,
    objects: Annotated[str, typer.Option(help="Comma-separated spec names.")] =
        "mallet,spatula,wooden_spoon,screwdriver,garden_shovel",
    resolution: Annotated[str, typer.Option(help="WxH in pixels.")] = "640x480",
    seed: Annotated[int, typer.Option(help="Dataset seed.")] = 0,
    workers: Annotated[int, typer.Option("--workers", "-j", help="Worker processes.",
                                         min=1)] = 1,
    resume: Annotated[bool, typer.Option(help="Continue a killed run in --out.")] = False,
    mask_format: Annotated[MaskFormat, typer.Option(help="COCO segmentation format.")] = "rle",
    renderer: Annotated[Literal["auto", "egl", "tiny"], typer.Option(
        help="pybullet renderer.")] = "auto",
) -> None:
    """Render a small labelled dataset of the shipped objects at random poses (no physics)."""
    from pydantic import ValidationError

    from datagen.demo import DemoConfig, run_demo

    try:
        w, h = _resolution(resolution)
        cfg = DemoConfig(images=images, objects=[o for o in objects.split(",") if o],
                         width=w, height=h, renderer=renderer,
                         intrinsics=(615.0 * w / 640, 615.0 * w / 640, (w - 1) / 2, (h - 1) / 2))
        manifest = run_demo(cfg, out, seed, workers, resume, mask_format,
                            _canonical(_command_line()))
    except ValidationError as e:
        raise _fail(InputError(validation_line(e))) from None
    except InputError as e:
        raise _fail(e) from None
    c = manifest["counts"]
    err.print(f"wrote {out}: {c['images']} images, {c['visible_instances']} visible instances, "
              f"{sum(c['parts'].values())} part masks ({manifest['run']['items_per_s']} images/s)")


@app.command()
def render(
    config: Annotated[Path | None, typer.Option("--config", help="Scene config YAML (every "
                                                "key of docs/usage.md#render).")] = None,
    preset: Annotated[Literal["pr", "dr", "mix"] | None, typer.Option(
        help="pr: textured room; dr: domain-randomized; mix: alternate (default).")] = None,
    objects: Annotated[str | None, typer.Option(help="Comma-separated spec names, or all.")] =
        None,
    scenes: Annotated[int | None, typer.Option(help="Scenes (physics drops).", min=1)] = None,
    views: Annotated[int | None, typer.Option(help="Camera views per scene.", min=1)] = None,
    resolution: Annotated[str | None, typer.Option(help="WxH in pixels.")] = None,
    intrinsics: Annotated[str | None, typer.Option(help="fx,fy,cx,cy in pixels.")] = None,
    camera: Annotated[Literal["zed", "xtion", "realsense"] | None, typer.Option(
        help="Camera preset (intrinsics scaled to --resolution).")] = None,
    backgrounds: Annotated[Path | None, typer.Option(help="Folder of photos for DR "
                                                     "backgrounds.")] = None,
    depth_noise: Annotated[Literal["none", "kinect", "stereo"] | None, typer.Option(
        help="Depth sensor model for the depth images.")] = None,
    formats: Annotated[str | None, typer.Option(help="coco,bop[,usd].")] = None,
    seed: Annotated[int, typer.Option(help="Dataset seed.")] = 0,
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("outputs/render"),
    workers: Annotated[int, typer.Option("--workers", "-j", help="Worker processes.",
                                         min=1)] = 1,
    resume: Annotated[bool, typer.Option(help="Continue a killed run in --out.")] = False,
    mask_format: Annotated[MaskFormat, typer.Option(help="COCO segmentation format.")] = "rle",
    renderer: Annotated[Literal["auto", "egl", "tiny"] | None, typer.Option(
        help="pybullet renderer.")] = None,
) -> None:
    """Synthetic scenes: objects dropped with physics, PR or DR style, many camera views."""
    from datagen.scene.config import load_config
    from datagen.scene.job import run_render

    try:
        over: dict = {"preset": preset, "scenes": scenes, "views": views,
                      "camera_model": camera, "depth_noise": depth_noise,
                      "renderer": renderer,
                      "backgrounds": str(backgrounds) if backgrounds else None}
        if objects is not None:
            if objects == "all":
                from datagen.paths import specs_dir
                from datagen.specs.load import find_specs

                over["objects"] = [p.stem for p in find_specs(specs_dir())]
            else:
                over["objects"] = [o for o in objects.split(",") if o]
        if resolution is not None:
            over["width"], over["height"] = _resolution(resolution)
        if intrinsics is not None:
            try:
                vals = tuple(float(v) for v in intrinsics.split(","))
            except ValueError:
                vals = ()
            if len(vals) != 4:
                raise InputError(f"--intrinsics {intrinsics!r}: expected fx,fy,cx,cy")
            over["intrinsics"] = vals
        if formats is not None:
            over["formats"] = [f for f in formats.split(",") if f]
        cfg = load_config(config, over)
        manifest = run_render(cfg, out, seed, workers, resume, mask_format,
                              _canonical(_command_line()))
    except InputError as e:
        raise _fail(e) from None
    c = manifest["counts"]
    err.print(f"wrote {out}: {c['images']} images of {cfg.scenes} scenes, "
              f"{c['visible_instances']} visible instances, {sum(c['parts'].values())} part "
              f"masks ({manifest['run']['items_per_s']} scenes/s)")


def _pair(text: str, name: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.replace(",", " ").split())
    except ValueError:
        raise InputError(f"{name} {text!r}: expected two numbers, e.g. 0.5,0.75") from None
    return lo, hi


@app.command()
def transmixup(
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
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path(
        "outputs/transmixup"),
    workers: Annotated[int, typer.Option("--workers", "-j", help="Worker processes.",
                                         min=1)] = 1,
    resume: Annotated[bool, typer.Option(help="Continue a killed run in --out.")] = False,
    image_format: Annotated[Literal["jpg", "png"], typer.Option(help="Output images.")] =
        "jpg",
) -> None:
    """Few-shot instance data by alpha-blended copy-paste (TrInSeg's TransMixup)."""
    from pydantic import ValidationError

    from datagen.transmixup.job import MixConfig, run_transmixup

    try:
        cfg = MixConfig(coco=str(coco_json.resolve()),
                        images_root=str(images_root.resolve()) if images_root else "",
                        shots=shots, num_images=num_images, max_pastes=max_pastes,
                        alpha=_pair(alpha, "--alpha"), rotate_deg=rotate,
                        scale=_pair(scale, "--scale"), shear_deg=shear, region=region,
                        occlusion=occlusion, min_visible=min_visible, image_format=image_format)
        man = run_transmixup(cfg, out, seed, workers, resume, _canonical(_command_line()))
    except ValidationError as e:
        raise _fail(InputError(validation_line(e))) from None
    except InputError as e:
        raise _fail(e) from None
    c = man["counts"]
    err.print(f"wrote {out}: {c['images']} images, {c['annotations']} instances "
              f"({c['pasted']} pasted) from {len(man['shots'])} shots "
              f"({man['run']['items_per_s']} images/s)")


@app.command()
def templates(
    coco_json: Annotated[Path, typer.Argument(help="A COCO instance file.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder.")],
    shots: Annotated[int, typer.Option(help="Annotated images to use.", min=1)] = 10,
    images_root: Annotated[Path | None, typer.Option(help="Where file_names are relative "
                                                     "to.")] = None,
    seed: Annotated[int, typer.Option(help="Random seed (shot choice).")] = 0,
) -> None:
    """Per-category templates: isolated instance patches (RGBA) and masks, centred."""
    from datagen.transmixup.job import write_templates

    try:
        man = write_templates(coco_json, out, shots, seed, images_root)
    except InputError as e:
        raise _fail(e) from None
    err.print(f"wrote {out}: {len(man['templates'])} templates of "
              f"{len(man['categories'])} categories")


@app.command("parts-from-poses")
def parts_from_poses(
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
    ycbv_compat: Annotated[bool, typer.Option(help="Also write the YCB-Video extension files "
                                              "(-obj_part_label.png, -aff_label.png, "
                                              "-meta.mat).")] = False,
    workers: Annotated[int, typer.Option("--workers", "-j", help="Worker processes.",
                                         min=1)] = 1,
    resume: Annotated[bool, typer.Option(help="Continue a killed run in --out.")] = False,
    mask_format: Annotated[MaskFormat, typer.Option(help="COCO segmentation format.")] = "rle",
    skip_bad: Annotated[bool, typer.Option(help="Skip unusable frames (listed in "
                                           "dataset.json) instead of stopping.")] = False,
    renderer: Annotated[Literal["auto", "egl", "tiny"], typer.Option(
        help="pybullet renderer.")] = "auto",
) -> None:
    """Affordance masks and object-part 6-DoF poses from a dataset's object poses."""
    from datagen.paths import specs_dir
    from datagen.poses.job import PfpConfig, run_parts_from_poses

    target = out or Path("outputs") / f"{dataset.resolve().name}-parts"
    try:
        cfg = PfpConfig(dataset=str(dataset.resolve()), layout=layout, split=split,
                        specs=str((specs or specs_dir()).resolve()),
                        id_map=str(id_map.resolve()) if id_map else "", frames=frames,
                        depth_test_mm=None if no_depth_test else depth_test,
                        ycbv_compat=ycbv_compat, renderer=renderer)
        manifest = run_parts_from_poses(cfg, target, workers, resume, mask_format, skip_bad,
                                        _canonical(_command_line()))
    except InputError as e:
        raise _fail(e) from None
    sm, c = manifest["summary"], manifest["counts"]
    err.print(f"wrote {target}: {sm['frames_labelled']} frames labelled, "
              f"{sm['frames_skipped']} skipped, {c['visible_instances']} visible instances, "
              f"{sum(c['parts'].values())} part masks ({manifest['run']['items_per_s']} "
              "frames/s)")


@app.command("sample-dataset")
def sample_dataset(
    out: Annotated[Path, typer.Argument(help="Folder to create.")],
    layout: Annotated[Literal["ycbv", "bop"], typer.Option(help="Dataset layout.")] = "ycbv",
    objects: Annotated[str, typer.Option(help="Comma-separated spec names.")] =
        "mallet,spatula,screwdriver",
    scenes: Annotated[int, typer.Option(help="Videos (YCB-Video) or scenes (BOP).",
                                        min=1)] = 2,
    frames: Annotated[int, typer.Option(help="Frames per scene.", min=1)] = 3,
    specs: Annotated[Path | None, typer.Option(help="Folder of part specs.")] = None,
    models: Annotated[list[Path] | None, typer.Option("--models", help="Extra folder to find "
                                                      "meshes in (repeatable).")] = None,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
) -> None:
    """Write a small YCB-Video- or BOP-layout dataset with known poses and an unmodelled
    occluder, rendered from meshes (to try parts-from-poses without downloading data)."""
    from datagen.sample_data import make_sample

    try:
        make_sample(out, layout, [o for o in objects.split(",") if o], scenes, frames, seed,
                    specs=specs, models_dirs=models or [])
    except InputError as e:
        raise _fail(e) from None
    err.print(f"wrote {out} ({layout} layout, {scenes * frames} frames)")


def _resolution(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--resolution {text!r}: expected WxH, e.g. 640x480") from None
    if w <= 0 or h <= 0:
        raise InputError(f"--resolution {text!r}: width and height must be positive")
    return w, h


@app.command()
def validate(
    dataset: Annotated[Path, typer.Argument(help="A datagen output folder.")],
) -> None:
    """Check every invariant of an output folder; exit 1 and list failures if any."""
    from datagen.io.validate import validate as run_validate

    try:
        rep = run_validate(dataset)
    except InputError as e:
        raise _fail(e) from None
    fails = rep.summary()
    if fails:
        for f in fails:
            err.print(f"FAIL {f}", markup=False, highlight=False)
        err.print(f"{dataset}: {len(rep.failures)} of {rep.checked} checks failed")
        raise typer.Exit(1)
    err.print(f"{dataset}: all {rep.checked} checks passed")
