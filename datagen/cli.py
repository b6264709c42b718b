"""Command-line interface. Each command: parse -> config -> one call into datagen.jobs.

Every command is registered through `command()`, which maps the domain errors (`InputError`,
a pydantic `ValidationError`) to one line on stderr and exit code 2.
"""

from __future__ import annotations

import functools
import inspect
import logging
import shlex
import sys
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal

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


def command(group: typer.Typer = app, name: str | None = None, **settings: Any) -> Callable:
    """Register `f` as a command of `group`, with the one error handler of the CLI and a
    `--verbose/-v` option of its own (so `-v` works after the command's name too)."""
    def register(f: Callable) -> Callable:
        @functools.wraps(f)
        def run(*args: Any, **kwargs: Any) -> Any:
            from pydantic import ValidationError

            if kwargs.pop("verbose", False):
                logging.getLogger().setLevel(logging.DEBUG)
            try:
                return f(*args, **kwargs)
            except ValidationError as e:
                raise _fail(InputError(validation_line(e))) from None
            except InputError as e:
                raise _fail(e) from None

        # the annotations resolved (this module defers them), so typer sees every
        # typer.Option inside Annotated, its help included
        hints = typing.get_type_hints(f, include_extras=True)
        sig = inspect.signature(f)
        sig = sig.replace(parameters=[q.replace(annotation=hints.get(q.name, q.annotation))
                                      for q in sig.parameters.values()])
        verbose = inspect.Parameter("verbose", inspect.Parameter.KEYWORD_ONLY, default=False,
                                    annotation=Annotated[bool, typer.Option(
                                        "--verbose", "-v", help="More log output.")])
        run.__signature__ = sig.replace(  # type: ignore[attr-defined]
            parameters=[*sig.parameters.values(), verbose])
        return group.command(name, **settings)(run)

    return register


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


# -- options shared by the dataset commands ----------------------------------------------------
Workers = Annotated[int, typer.Option("--workers", "-j", help="Worker processes (local) or "
                                      "CPUs of a local Ray.", min=1)]
Resume = Annotated[bool, typer.Option(help="Continue a killed run in --out (any backend).")]
Overwrite = Annotated[bool, typer.Option(help="Delete what --out holds first (a datagen output "
                                         "or any folder without the inputs), on purpose.")]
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


# -- specs ---------------------------------------------------------------------------------------
@command(specs_app, "check")
def specs_check(
    directory: Annotated[Path | None, typer.Argument(help="Folder of specs (default: shipped "
                                                          "part_specs/).")] = None,
    models: Models = None,
) -> None:
    """Validate every part spec; split the meshes that can be found into parts."""
    from datagen.jobs.specs import check_specs

    raise typer.Exit(0 if check_specs(directory, models or [], Console()) else 2)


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


# -- dataset commands ---------------------------------------------------------------------------
@command()
def demo(
    ctx: typer.Context,
    out: Annotated[Path, typer.Option("--out", help="Output dataset folder.")] = Path(
        "outputs/demo"),
    images: Annotated[int, typer.Option(help="Number of images.", min=1)] = 12,
    objects: Annotated[str, typer.Option(help="Comma-separated spec names.")] =
        "mallet,spatula,wooden_spoon,screwdriver,garden_shovel",
    resolution: Annotated[str, typer.Option(help="WxH in pixels.")] = "640x480",
    formats: Annotated[str, typer.Option(help="coco,bop (writers by name).")] = "coco,bop",
    seed: Annotated[int, typer.Option(help="Dataset seed (0 or more).", min=0)] = 0,
    workers: Workers = 1,
    resume: Resume = False,
    overwrite: Overwrite = False,
    backend: BackendOpt = "local",
    ray_address: RayAddress = "",
    mask_format: Annotated[MaskFormat, typer.Option(help="COCO segmentation format.")] = "rle",
    renderer: Annotated[Renderer, typer.Option(help="pybullet renderer.")] = "auto",
    contiguous_ids: ContiguousIds = False,
) -> None:
    """Render a small labelled dataset of the shipped objects at random poses (no physics)."""
    from datagen.jobs.demo import DemoConfig, run_demo

    w, h = _resolution(resolution)
    cfg = DemoConfig(images=images, objects=_list(objects), width=w, height=h,
                     renderer=renderer, formats=_list(formats),  # type: ignore[arg-type]
                     contiguous_ids=contiguous_ids)
    manifest = run_demo(cfg, out, seed, resume=resume, overwrite=overwrite, mask_format=mask_format,
                        command=recorded_command(ctx),
                        backend=_backend(backend, workers, ray_address))
    c = manifest["counts"]
    say.print(f"wrote {out}: {c['images']} images, {c['visible_instances']} visible instances, "
              f"{sum(c['parts'].values())} part masks ({manifest['run']['items_per_s']} images/s)")


def _render_defaults() -> dict[str, Any]:
    from datagen.scene.config import RenderConfig

    return {k: f.get_default(call_default_factory=True)
            for k, f in RenderConfig.model_fields.items()}


#: render's options are None unless given, so a --config file can set the same keys; the
#: help shows the defaults of RenderConfig instead
RD = _render_defaults()
#: RenderConfig keys with a command-line option (the rest are set in --config only)
RENDER_OPTION_KEYS = {"preset", "objects", "scenes", "views", "width", "height", "intrinsics",
                      "camera_model", "backgrounds", "depth_noise", "formats", "renderer",
                      "bop_split", "bop_targets", "bop_visib_delta", "contiguous_ids"}


def _shown(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return ",".join(_shown(x) for x in v) if v else "none"
    if hasattr(v, "model_dump"):
        return ", ".join(f"{k}={_shown(x)}" for k, x in v.model_dump().items())
    return "none" if v in ("", None) else str(v)


RENDER_EPILOG = "Keys only a --config YAML sets, with their defaults: " + "; ".join(
    f"{k} = {_shown(v) if k != 'specs' else 'the shipped part_specs/'}"
    for k, v in RD.items() if k not in RENDER_OPTION_KEYS) + ". See docs/usage.md#render."


@command(epilog=RENDER_EPILOG)
def render(
    ctx: typer.Context,
    config: Annotated[Path | None, typer.Option("--config", help="Scene config YAML (every "
                                                "key of docs/usage.md#render).")] = None,
    preset: Annotated[Literal["pr", "dr", "mix", "pair"] | None, typer.Option(
        help="pr: textured room; dr: domain-randomized; mix: alternate; pair: every scene "
             "and camera as PR and DR with identical labels.",
        show_default=RD["preset"])] = None,
    objects: Annotated[str | None, typer.Option(help="Comma-separated spec names, or all.",
                                                show_default=_shown(RD["objects"]))] = None,
    scenes: Annotated[int | None, typer.Option(help="Scenes (physics drops).", min=1,
                                               show_default=str(RD["scenes"]))] = None,
    views: Annotated[int | None, typer.Option(help="Camera views per scene.", min=1,
                                              show_default=str(RD["views"]))] = None,
    resolution: Annotated[str | None, typer.Option(
        help="WxH in pixels.", show_default=f"{RD['width']}x{RD['height']}")] = None,
    intrinsics: Annotated[str | None, typer.Option(
        help="fx,fy,cx,cy in pixels.", show_default="the --camera preset")] = None,
    camera: Annotated[Literal["zed", "xtion", "realsense", "ycbv"] | None, typer.Option(
        help="Camera preset (intrinsics scaled to --resolution).",
        show_default=RD["camera_model"])] = None,
    backgrounds: Annotated[Path | None, typer.Option(
        help="Folder of photos for DR backgrounds.", show_default="random textures")] = None,
    depth_noise: Annotated[Literal["none", "kinect", "stereo"] | None, typer.Option(
        help="Depth sensor model for the depth images.",
        show_default=RD["depth_noise"])] = None,
    formats: Annotated[str | None, typer.Option(help="Writers by name: coco,bop[,usd].",
                                                show_default=_shown(RD["formats"]))] = None,
    seed: Annotated[int, typer.Option(help="Dataset seed (0 or more).", min=0)] = 0,
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("outputs/render"),
    workers: Workers = 1,
    resume: Resume = False,
    overwrite: Overwrite = False,
    backend: BackendOpt = "local",
    ray_address: RayAddress = "",
    mask_format: Annotated[MaskFormat, typer.Option(help="COCO segmentation format.")] = "rle",
    renderer: Annotated[Renderer | None, typer.Option(help="pybullet renderer.",
                                                      show_default=RD["renderer"])] = None,
    bop_split: Annotated[str | None, typer.Option(
        help="BOP split folder.", show_default="train_pbr for JPEG images, train for PNG")] = None,
    bop_targets: Annotated[bool | None, typer.Option(
        "--bop-targets", help="Also write test_targets_bop19.json.", show_default=False)] = None,
    bop_visib_delta: Annotated[float | None, typer.Option(
        metavar="MM", help="scene_gt_info and mask_visib/ by BOP's depth rule with this "
        "delta (15, or 5 as BOP's PBR sets) instead of the exact labels.",
        show_default="exact labels")] = None,
    contiguous_ids: Annotated[bool | None, typer.Option(
        "--contiguous-ids", help="objects.json category ids 1..C (object_id keeps the spec "
        "id).", show_default=False)] = None,
    refer: Annotated[bool, typer.Option("--refer", help="Then write referring expressions "
                                        "(datagen refer OUT with its defaults).")] = False,
) -> None:
    """Synthetic scenes: objects dropped with physics, PR or DR style, many camera views."""
    from datagen.jobs.render import run_render
    from datagen.scene.config import load_config

    over: dict = {"preset": preset, "scenes": scenes, "views": views, "camera_model": camera,
                  "depth_noise": depth_noise, "renderer": renderer,
                  "backgrounds": str(backgrounds) if backgrounds else None,
                  "bop_split": bop_split, "bop_targets": bop_targets,
                  "bop_visib_delta": bop_visib_delta, "contiguous_ids": contiguous_ids}
    if objects is not None:
        if objects == "all":
            from datagen.paths import specs_dir
            from datagen.specs.load import find_specs

            over["objects"] = [p.stem for p in find_specs(specs_dir())]
        else:
            over["objects"] = _list(objects)
    if resolution is not None:
        over["width"], over["height"] = _resolution(resolution)
    if intrinsics is not None:
        over["intrinsics"] = _numbers(intrinsics, "--intrinsics", 4, "fx,fy,cx,cy")
    if formats is not None:
        over["formats"] = _list(formats)
    cfg = load_config(config, over)
    manifest = run_render(cfg, out, seed, resume=resume, overwrite=overwrite,
                          mask_format=mask_format,
                          command=recorded_command(ctx),
                          backend=_backend(backend, workers, ray_address))
    c = manifest["counts"]
    say.print(f"wrote {out}: {c['images']} images of {cfg.scenes} scenes, "
              f"{c['visible_instances']} visible instances, {sum(c['parts'].values())} part "
              f"masks ({manifest['run']['items_per_s']} scenes/s)")
    if refer:
        from datagen.jobs.refer import ReferConfig, run_refer

        _say_refer(out, run_refer(ReferConfig(out=str(Path(out).resolve()),
                                              overwrite=overwrite or resume)))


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
    seed: Annotated[int, typer.Option(help="Random seed (0 or more).", min=0)] = 0,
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
) -> None:
    """Per-category templates: isolated instance patches (RGBA) and masks, centred."""
    from datagen.jobs.templates import write_templates

    man = write_templates(coco_json, out, shots, seed, images_root)
    say.print(f"wrote {out}: {len(man['templates'])} templates of "
              f"{len(man['categories'])} categories")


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
    ycbv_compat: Annotated[bool, typer.Option(help="Also write the YCB-Video extension files "
                                              "(-obj_part_label.png, -aff_label.png, "
                                              "-meta.mat).")] = False,
    workers: Workers = 1,
    resume: Resume = False,
    overwrite: Overwrite = False,
    backend: BackendOpt = "local",
    ray_address: RayAddress = "",
    mask_format: Annotated[MaskFormat, typer.Option(help="COCO segmentation format.")] = "rle",
    skip_bad: Annotated[bool, typer.Option(help="Skip unusable frames (listed in "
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


@command()
def refer(
    out: Annotated[Path, typer.Argument(help="A datagen output (render, demo, "
                                        "parts-from-poses, label-icp + parts-from-poses).")],
    templates: Annotated[Path | None, typer.Option(help="Sentence templates YAML.",
                                                   show_default="shipped")] = None,
    kinds: Annotated[str, typer.Option(help="Comma-separated expression kinds.")] =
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


def _say_refer(out: Path, man: dict) -> None:
    by = man["by_kind"]
    say.print(f"wrote {out}/refer: {man['refs']} object refs, {man['part_refs']} part refs ("
              + ", ".join(f"{k} {v['written']}" for k, v in by.items()) + "); dropped as "
              "ambiguous: " + ", ".join(f"{k} {v['dropped_ambiguous']}" for k, v in by.items()
                                         if k != "part"))


# -- eval -------------------------------------------------------------------------------------
@command(eval_app, "poses")
def eval_poses(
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

    report = evaluate_poses(gt, pred, parts=parts, symmetric=symmetric, split=split,
                            specs=specs, bop=bop)
    write_report(report, out)
    print_table(report["poses"], say)


@command(eval_app, "masks")
def eval_masks(
    gt: Annotated[Path, typer.Argument(help="Ground truth: a COCO file of ours, or a datagen "
                                       "output (with --view).")],
    pred: Annotated[Path, typer.Argument(help="A COCO results .json list, or a folder of "
                                         "label PNGs.")],
    view: Annotated[str, typer.Option(help="objects, parts or affordances (the coco/ file of "
                                      "a datagen output).")] = "objects",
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
    mirror: Annotated[bool, typer.Option(help="Also try each template mirrored.")] = True,
) -> None:
    """TrInSeg's template filter: keep a predicted instance whose mask matches a template of
    its class after turning, scaling and mirroring, and whose score passes."""
    from datagen.jobs.filter_templates import filter_predictions

    if out.resolve() == pred.resolve():
        raise InputError("--out must not be the predictions file", out)
    r = filter_predictions(pred, templates, out, threshold, score_threshold, mode, mirror)
    say.print(f"wrote {out}: kept {r['kept']} of {r['predictions']} predictions")
    say.print("| eta_c | " + " | ".join(r["kept_fraction_by_threshold"]["iou"]) + " |")
    say.print("|---" * (1 + len(r["kept_fraction_by_threshold"]["iou"])) + "|")
    for m, row in r["kept_fraction_by_threshold"].items():
        label = "IoU >= eta_c" if m == "iou" else "1 - IoU <= eta_c"
        say.print(f"| {label} | " + " | ".join(f"{v:.2f}" for v in row.values()) + " |")


@command(name="label-icp")
def label_icp(
    ctx: typer.Context,
    capture: Annotated[Path, typer.Argument(help="An RGB-D capture folder (rgb/, depth/, "
                                            "camera.json) or a BOP scene folder.")],
    objects: Annotated[str, typer.Option(help="Comma-separated spec names of the objects "
                                         "in the scene.")] = "",
    models: Models = None,
    init: Annotated[Path | None, typer.Option(help="init.yaml: per object T_world_obj or "
                                              ">= 3 point pairs.")] = None,
    global_init: Annotated[bool, typer.Option("--global", help="Find each object without "
                                              "an initial pose (FPFH + RANSAC).")] = False,
    specs: Annotated[Path | None, typer.Option(help="Folder of part specs.",
                                               show_default="shipped part_specs/")] = None,
    out: Annotated[Path | None, typer.Option("--out", help="Output folder.",
                                             show_default="outputs/<capture>-icp")] = None,
    voxel: Annotated[float, typer.Option(help="TSDF voxel size in metres.", min=0.001,
                                         max=0.05)] = 0.004,
    per_frame: Annotated[bool, typer.Option("--per-frame", help="Polish each frame's pose "
                                            "on its own depth (bounded).")] = False,
    min_coverage: Annotated[float, typer.Option(help="Refuse fits whose visible surface "
                                                "coverage is lower.", min=0, max=1)] = 0.7,
    min_fitness: Annotated[float, typer.Option(help="Refuse fits whose ICP fitness is "
                                               "lower.", min=0, max=1)] = 0.3,
    visib_delta: Annotated[float, typer.Option(metavar="MM", help="mask_visib by BOP's depth "
                                               "rule with this delta.", min=0.1)] = 15.0,
    bop_split: Annotated[str, typer.Option(help="BOP split folder.")] = "train",
    fuse_only: Annotated[bool, typer.Option("--fuse-only", help="Only fuse: write scene.ply "
                                            "and the trajectory (to pick init pairs on).")]
        = False,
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
                    min_fitness=min_fitness, visib_delta_mm=visib_delta, bop_split=bop_split,
                    fuse_only=fuse_only)
    man = run_label_icp(cfg, target, command=recorded_command(ctx))
    if fuse_only:
        say.print(f"wrote {target}: scene.ply fused from {man['capture']['frames']} frames "
                  f"(trajectory {man['trajectory']['source']})")
        return
    worst = min(man["objects"].values(), key=lambda o: o["coverage"])
    say.print(f"wrote {target}: {len(man['objects'])} objects in {man['capture']['frames']} "
              f"frames (trajectory {man['trajectory']['source']}; lowest coverage "
              f"{worst['coverage']:.2f}, largest RMSE "
              f"{max(o['rmse_mm'] for o in man['objects'].values()):.1f} mm)")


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
    frames: Annotated[int, typer.Option(help="Frames per scene.", min=1)] = 3,
    specs: Annotated[Path | None, typer.Option(help="Folder of part specs.")] = None,
    models: Models = None,
    seed: Annotated[int, typer.Option(help="Random seed (0 or more).", min=0)] = 0,
) -> None:
    """Write a small YCB-Video- or BOP-layout dataset with known poses and an unmodelled
    occluder (to try parts-from-poses), or an RGB-D capture with its true poses (to try
    label-icp), rendered from meshes."""
    from datagen.jobs.sample_dataset import make_sample

    source = ctx.get_parameter_source("frames")
    frames_given = source is not None and source.name != "DEFAULT"
    if layout == "capture":  # one scene: an orbit of `frames` views (60 unless given)
        from datagen.jobs.sample_capture import make_capture

        n = frames if frames_given else 60
        make_capture(out, _list(objects), n, seed, models_dirs=models or [], specs=specs)
        say.print(f"wrote {out} (capture layout, {n} frames; truth.json holds the poses)")
        return
    make_sample(out, layout, _list(objects), scenes, frames, seed, specs=specs,
                models_dirs=models or [])
    say.print(f"wrote {out} ({layout} layout, {scenes * frames} frames)")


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


def run() -> None:
    """The `datagen` entry point: the typer app, with command-line usage errors (an unknown
    option, a value out of range) as one line `error: ...` and exit code 2, like every
    other bad input."""
    try:
        rc = app(prog_name="datagen", standalone_mode=False)
    except (KeyboardInterrupt, EOFError):
        err.print("aborted", highlight=False)
        sys.exit(130)
    except Exception as e:  # click's UsageError / BadParameter (typer vendors click)
        fmt = getattr(e, "format_message", None)
        if fmt is None or not hasattr(e, "exit_code"):
            raise
        ctx = getattr(e, "ctx", None)
        where = f"{ctx.command_path}: " if ctx is not None else ""
        if fmt():  # (no arguments at all: the help was shown, nothing to add)
            err.print(f"error: {where}{fmt()}", markup=False, highlight=False,
                      soft_wrap=True)
        sys.exit(2)
    sys.exit(rc if isinstance(rc, int) else 0)
