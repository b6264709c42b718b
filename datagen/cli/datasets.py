"""The commands that write datasets: demo, render, transmixup, templates,
parts-from-poses, label-icp, sample-dataset."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import typer

from datagen.cli.core import (
    BackendOpt,
    ContiguousIds,
    MaskFormat,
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
    _resolution,
    _say_refer,
    command,
    err,
    recorded_command,
    say,
)


@command()
def demo(
    ctx: typer.Context,
    out: Annotated[Path, typer.Option("--out", help="Output dataset folder.")] = Path(
        "outputs/demo"),
    images: Annotated[int, typer.Option(help="Number of images.", min=1)] = 12,
    objects: Annotated[str, typer.Option(
        help="Comma-separated spec names.",
        show_default="mallet, spatula, wooden_spoon, screwdriver, garden_shovel")] =
        "mallet,spatula,wooden_spoon,screwdriver,garden_shovel",
    resolution: Annotated[str, typer.Option(help="WxH in pixels.")] = "640x480",
    formats: Annotated[str, typer.Option(help="coco,bop (writers by name).")] = "coco,bop",
    seed: Seed = 0,
    workers: Workers = 1,
    resume: Resume = False,
    overwrite: Overwrite = False,
    backend: BackendOpt = "local",
    ray_address: RayAddress = "",
    mask_format: Annotated[MaskFormat, typer.Option(help="COCO segmentation format.")] = "rle",
    renderer: Annotated[Literal["auto", "egl", "tiny", "cycles"], typer.Option(
        help="pybullet renderer, or cycles: the colour image by Blender's path tracer "
             "(needs datagen[cycles]; the labels stay pybullet's).")] = "auto",
    samples: Annotated[int, typer.Option(min=1, help="--renderer cycles: paths per pixel.")] = 32,
    contiguous_ids: ContiguousIds = False,
) -> None:
    """Render a small labelled dataset of the shipped objects at random poses (no physics)."""
    from datagen.jobs.demo import DemoConfig, run_demo

    w, h = _resolution(resolution)
    cfg = DemoConfig(images=images, objects=_list(objects), width=w, height=h,
                     renderer=renderer, formats=_list(formats),  # type: ignore[arg-type]
                     contiguous_ids=contiguous_ids, samples=samples)
    manifest = run_demo(cfg, out, seed, resume=resume, overwrite=overwrite, mask_format=mask_format,
                        command=recorded_command(ctx),
                        backend=_backend(backend, workers, ray_address))
    c = manifest["counts"]
    say.print(f"wrote {out}: {c['images']} images, {c['visible_instances']} visible instances, "
              f"{sum(c['parts'].values())} part masks ({manifest['run']['items_per_s']} images/s)")


def _render_defaults() -> dict[str, Any]:
    """RenderConfig's defaults as datagen/data/render_defaults.json holds them: importing
    RenderConfig (pydantic, numpy) here would cost every command, `--help` included, 0.1 s.
    tests/test_cli.py checks the file against RenderConfig; rewrite it with
    `python -m datagen.scene.config`."""
    import json
    from importlib.resources import files

    return json.loads(files("datagen.data").joinpath("render_defaults.json").read_text())


#: render's options are None unless given, so a --config file can set the same keys; the
#: help shows the defaults of RenderConfig instead
RD = _render_defaults()


def _same(v: Any) -> Any:
    return v


def _objects_value(text: str) -> list[str]:
    if text != "all":
        return _list(text)
    from datagen.paths import specs_dir
    from datagen.specs.load import find_specs

    return [p.stem for p in find_specs(specs_dir())]


#: render's options that set RenderConfig keys, the one place they are mapped: parameter ->
#: (config key(s), "cycles.x" for a nested key; its value from the parsed option). An
#: option left at None (or a flag not given) leaves the key to --config or the default.
RENDER_OPTIONS: dict[str, tuple[str | tuple[str, str], Any]] = {
    "preset": ("preset", _same), "objects": ("objects", _objects_value),
    "scenes": ("scenes", _same), "views": ("views", _same),
    "resolution": (("width", "height"), lambda t: _resolution(t)),
    "intrinsics": ("intrinsics", lambda t: _numbers(t, "--intrinsics", 4, "fx,fy,cx,cy")),
    "camera": ("camera_model", _same), "backgrounds": ("backgrounds", str),
    "textures": ("textures", str), "supersample": ("supersample", _same),
    "no_shadows": ("shadows", lambda v: False), "sensor_effects": ("sensor_effects", _same),
    "depth_noise": ("depth_noise", _same), "formats": ("formats", _list),
    "bop_split": ("bop_split", _same), "bop_targets": ("bop_targets", _same),
    "bop_visib_delta": ("bop_visib_delta", _same),
    "contiguous_ids": ("contiguous_ids", _same), "renderer": ("renderer", _same),
    "samples": ("cycles.samples", _same), "hdri": ("cycles.hdri", str),
}
#: RenderConfig keys with a command-line option (the rest are set in --config only)
RENDER_OPTION_KEYS = {k.split(".")[0] for key, _ in RENDER_OPTIONS.values()
                      for k in (key if isinstance(key, tuple) else (key,))}


def _render_overrides(params: dict[str, Any]) -> dict[str, Any]:
    """The config keys render's given options set (RENDER_OPTIONS), nested ones nested."""
    over: dict[str, Any] = {}
    for name, (key, value_of) in RENDER_OPTIONS.items():
        given = params.get(name)
        if given is None or given is False:  # not given (flags: not set)
            continue
        value = value_of(given)
        if isinstance(key, tuple):
            over.update(zip(key, value, strict=True))
        elif "." in key:
            top, sub = key.split(".")
            over.setdefault(top, {})[sub] = value
        else:
            over[key] = value
    return over


def _shown(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return ",".join(_shown(x) for x in v) if v else "none"
    if isinstance(v, dict):
        return ", ".join(f"{k}={_shown(x)}" for k, x in v.items())
    return "none" if v in ("", None) else str(v)


#: nested keys with an option ("cycles.samples"): the rest of their block is config-only
_NESTED_OPTIONS = {key for key, _ in RENDER_OPTIONS.values()
                   if isinstance(key, str) and "." in key}


def _config_only(k: str, v: Any) -> str | None:
    if k == "specs":
        return f"{k} = the shipped part_specs/"
    if isinstance(v, dict) and any(n.startswith(f"{k}.") for n in _NESTED_OPTIONS):
        rest = {s: x for s, x in v.items() if f"{k}.{s}" not in _NESTED_OPTIONS}
        return f"{k}: {_shown(rest)}" if rest else None
    return None if k in RENDER_OPTION_KEYS else f"{k} = {_shown(v)}"


RENDER_EPILOG = "Keys only a --config YAML sets, with their defaults: " + "; ".join(
    line for k, v in RD.items() if (line := _config_only(k, v)) is not None
) + ". See docs/usage.md#datagen-render."


@command(epilog=RENDER_EPILOG)
def render(
    ctx: typer.Context,
    config: Annotated[Path | None, typer.Option("--config", help="Scene config YAML (its keys: "
                                                "docs/usage.md, section render).")] = None,
    preset: Annotated[Literal["pr", "dr", "mix", "pair"] | None, typer.Option(
        help="pr: a room made per scene; dr: domain-randomized; mix: alternate; pair: every scene "
             "and camera as PR and DR with identical labels.",
        show_default=RD["preset"])] = None,
    objects: Annotated[str | None, typer.Option(help="Comma-separated spec names, or all.",
                                                show_default=", ".join(RD["objects"]))] = None,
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
    textures: Annotated[Path | None, typer.Option(
        help="Folder of photo textures (e.g. DTD) for tables, floors, walls and DR surfaces.",
        show_default="procedural materials")] = None,
    supersample: Annotated[int | None, typer.Option(
        min=1, max=4, help="Colour samples per pixel along each axis on edges (1 = none).",
        show_default=str(RD["supersample"]))] = None,
    no_shadows: Annotated[bool, typer.Option(
        "--no-shadows", help="Without the soft shadows and ambient occlusion (a config's "
        "shadows: false).")] = False,
    sensor_effects: Annotated[bool | None, typer.Option(
        "--sensor-effects", help="DR: random exposure, blur, noise and JPEG quality per view.",
        show_default=False)] = None,
    depth_noise: Annotated[Literal["none", "xtion", "kinect", "stereo"] | None, typer.Option(
        help="Depth sensor model for the depth images (xtion = kinect: PrimeSense "
             "structured light fitted to real Xtion depth; stereo: RealSense-like).",
        show_default=RD["depth_noise"])] = None,
    formats: Annotated[str | None, typer.Option(help="Writers by name: coco,bop[,usd].",
                                                show_default=_shown(RD["formats"]))] = None,
    seed: Seed = 0,
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("outputs/render"),
    workers: Workers = 1,
    resume: Resume = False,
    overwrite: Overwrite = False,
    backend: BackendOpt = "local",
    ray_address: RayAddress = "",
    mask_format: Annotated[MaskFormat, typer.Option(help="COCO segmentation format.")] = "rle",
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
    renderer: Annotated[Literal["raycast", "cycles"] | None, typer.Option(
        help="Colour image: raycast (datagen's shading, fast) or cycles (Blender's path "
             "tracer, needs datagen[cycles]; same labels).",
        show_default=RD["renderer"])] = None,
    samples: Annotated[int | None, typer.Option(
        min=1, help="Cycles: paths per pixel.", show_default=str(RD["cycles"]["samples"]))] = None,
    hdri: Annotated[Path | None, typer.Option(
        metavar="FILE", help="Cycles: an HDR environment image lighting the scene.",
        show_default="the ambient colour")] = None,
    refer: Annotated[bool, typer.Option("--refer", help="Then write referring expressions "
                                        "(datagen refer OUT with its defaults).")] = False,
) -> None:
    """Synthetic scenes: objects dropped with physics, PR or DR style, many camera views."""
    from datagen.scene.config import load_config

    over = _render_overrides(ctx.params)
    cfg = load_config(config, over)  # a bad option is refused before the renderer loads
    from datagen.jobs.render import run_render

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
) -> None:
    """Per-category templates: isolated instance patches (RGBA) and masks, centred."""
    from datagen.jobs.templates import write_templates

    man = write_templates(coco_json, out, shots, seed, images_root)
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
    mask_format: Annotated[MaskFormat, typer.Option(help="COCO segmentation format.")] = "rle",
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
    global_init: Annotated[bool, typer.Option("--global", help="Find each object without "
                                              "an initial pose (FPFH + RANSAC).")] = False,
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


