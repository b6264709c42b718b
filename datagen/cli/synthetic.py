"""The commands that make synthetic scenes: demo (objects at random poses) and render
(physics drops, PR/DR, raycast or Cycles colour), with render's options mapped to its
RenderConfig keys in one table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import typer

from datagen.cli.core import (
    BackendOpt,
    ContiguousIds,
    MaskFormatOpt,
    Models,
    Overwrite,
    RayAddress,
    Resume,
    Seed,
    Workers,
    _backend,
    _list,
    _numbers,
    _resolution,
    _say_refer,
    command,
    recorded_command,
    say,
)
from datagen.errors import InputError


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
    mask_format: MaskFormatOpt = "rle",
    renderer: Annotated[Literal["auto", "egl", "tiny", "cycles"], typer.Option(
        help="pybullet renderer, or cycles: the colour image by Blender's path tracer "
             "(needs datagen[cycles]; the labels stay pybullet's).")] = "auto",
    samples: Annotated[int, typer.Option(min=1, help="--renderer cycles: paths per pixel.")] = 32,
    contiguous_ids: ContiguousIds = False,
    models: Models = None,
) -> None:
    """Render a small labelled dataset of the shipped objects at random poses (no physics)."""
    from datagen.jobs.demo import DemoConfig, run_demo

    w, h = _resolution(resolution)
    cfg = DemoConfig(images=images, objects=_list(objects), width=w, height=h,
                     renderer=renderer, formats=_list(formats),  # type: ignore[arg-type]
                     contiguous_ids=contiguous_ids, samples=samples,
                     models=[str(m.resolve()) for m in models or []])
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
    "camera_model": ("camera_model", _same), "camera_old": ("camera_model", _same),
    "backgrounds": ("backgrounds", str),
    "textures": ("textures", str), "supersample": ("supersample", _same),
    "no_shadows": ("shadows", lambda v: False), "sensor_effects": ("sensor_effects", _same),
    "depth_noise": ("depth_noise", _same), "formats": ("formats", _list),
    "rgb_sensor": ("rgb_sensor", _same),
    "bop_split": ("bop_split", _same), "bop_targets": ("bop_targets", _same),
    "bop_visib_delta": ("bop_visib_delta", _same),
    "contiguous_ids": ("contiguous_ids", _same), "renderer": ("renderer", _same),
    "samples": ("cycles.samples", _same), "hdri": ("cycles.hdri", str),
    "pybullet_backend": ("pybullet.backend", _same),
    "models": ("models", lambda v: [str(p) for p in v]),
    "placement": ("placement", _same),
}
#: RenderConfig keys with a command-line option (the rest are set in --config only)
RENDER_OPTION_KEYS = {k.split(".")[0] for key, _ in RENDER_OPTIONS.values()
                      for k in (key if isinstance(key, tuple) else (key,))}


def _render_overrides(params: dict[str, Any]) -> dict[str, Any]:
    """The config keys render's given options set (RENDER_OPTIONS), nested ones nested."""
    over: dict[str, Any] = {}
    for name, (key, value_of) in RENDER_OPTIONS.items():
        given = params.get(name)
        if given is None or given is False or given in ((), []):  # not given (a flag: not
            continue  # set; a repeatable option such as --models: empty)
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
        help="fx,fy,cx,cy in pixels.", show_default="the --camera-model preset")] = None,
    camera_model: Annotated[Literal["zed", "xtion", "realsense", "ycbv"] | None, typer.Option(
        "--camera-model", help="Camera preset (intrinsics scaled to --resolution).",
        show_default=RD["camera_model"])] = None,
    camera_old: Annotated[Literal["zed", "xtion", "realsense", "ycbv"] | None, typer.Option(
        "--camera", hidden=True, help="The earlier name of --camera-model.")] = None,
    placement: Annotated[Literal["auto", "drop", "upright", "mixed"] | None, typer.Option(
        help="How objects come to rest: drop (physics from random orientations), upright "
             "(each on its natural base), mixed (most standing, some lying or leaning); "
             "auto: mixed for PR and pair scenes, drop for DR.",
        show_default=RD["placement"])] = None,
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
    rgb_sensor: Annotated[Literal["none", "xtion"] | None, typer.Option(
        help="Colour camera model applied to the drawn image (xtion: fitted to YCB-Video's "
             "Asus Xtion; none: as drawn).", show_default=RD["rgb_sensor"])] = None,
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
    mask_format: MaskFormatOpt = "rle",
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
    renderer: Annotated[Literal["raycast", "cycles", "pybullet"] | None, typer.Option(
        help="Colour image: raycast (datagen's shading), cycles (Blender's path tracer, "
             "needs datagen[cycles]) or pybullet (EGL / TinyRenderer, the fastest); same "
             "labels.",
        show_default=RD["renderer"])] = None,
    pybullet_backend: Annotated[Literal["auto", "egl", "tiny"] | None, typer.Option(
        help="pybullet: auto = EGL where its plugin loads, else TinyRenderer.",
        show_default=RD["pybullet"]["backend"])] = None,
    samples: Annotated[int | None, typer.Option(
        min=1, help="Cycles: paths per pixel.", show_default=str(RD["cycles"]["samples"]))] = None,
    hdri: Annotated[Path | None, typer.Option(
        metavar="FILE", help="Cycles: an HDR environment image lighting the scene.",
        show_default="the ambient colour")] = None,
    refer: Annotated[bool, typer.Option("--refer", help="Then write referring expressions "
                                        "(datagen refer OUT with its defaults).")] = False,
    models: Models = None,
) -> None:
    """Synthetic scenes: objects dropped with physics, PR or DR style, many camera views."""
    from datagen.scene.config import load_config

    if camera_old is not None and camera_model not in (None, camera_old):
        raise InputError(f"--camera {camera_old} and --camera-model {camera_model}: --camera is "
                         "the earlier name of --camera-model; give one")
    over = _render_overrides(ctx.params)
    cfg = load_config(config, over)  # a bad option is refused before the renderer loads
    if config is not None:  # the config file is an input too: never inside --out
        from datagen.outdir import check_spares_inputs

        check_spares_inputs(out, (config,), replace=overwrite)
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
