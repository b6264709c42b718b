"""`datagen bake-textures`: texture images of the objects from posed real frames."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from datagen.cli.core import Overwrite, _list, command, recorded_command, refuse_empty, say
from datagen.errors import InputError


@command(name="bake-textures")
def bake_textures(
    ctx: typer.Context,
    source: Annotated[Path, typer.Argument(help="Posed real frames: a YCB-Video video folder "
                                           "(data/NNNN) or a root holding one video, a BOP "
                                           "scene folder, or a label-icp output.")],
    models: Annotated[Path, typer.Option("--models", help="The models folder the poses refer "
                                         "to (YCB-Video, flat or BOP layout).")],
    out: Annotated[Path, typer.Option("--out", help="Output models folder (the layout and "
                                      "frame of --models).")],
    frames: Annotated[str, typer.Option(help="Frame numbers to bake from, e.g. 1-10 or "
                                        "1,3,5-9 (default: all).")] = "",
    objects: Annotated[str, typer.Option(help="Comma-separated objects to bake (default: "
                                         "every object of the frames).")] = "",
    resolution: Annotated[str, typer.Option(help="Texture side in texels (16..8192).")] =
        "2048",
    overwrite: Overwrite = False,
) -> None:
    """Bake each object's real print and colour from posed RGB-D frames into a texture (its
    own UVs, else an xatlas atlas): texels seen by depth test against the measured depth and
    the other objects, inside the visible mask, combined robustly over frames with per-frame
    exposure gains. Writes a models folder that render, demo and specs read with --models."""
    from datagen.bake.uvmap import check_resolution
    from datagen.jobs.bake_textures import BakeTexturesConfig, run_bake_textures

    refuse_empty(ctx, frames=frames, objects=objects)
    try:
        res = int(resolution.strip())
    except ValueError:
        raise InputError(f"--resolution {resolution!r}: expected a whole number of texels, "
                         "e.g. 2048") from None
    cfg = BakeTexturesConfig(source=str(source.resolve()), models=str(models.resolve()),
                             frames=frames, objects=_list(objects),
                             resolution=check_resolution(res), overwrite=overwrite)
    man = run_bake_textures(cfg, out, command=recorded_command(ctx))
    say.print(_table(man))
    say.print(f"wrote {out}: {len(man['objects'])} baked models from "
              f"{len(man['source']['frames'])} frames ({man['cpu_s']:.0f} s CPU)")


def _table(man: dict):  # noqa: ANN202 - rich Table
    from rich.table import Table

    t = Table(title="bake-textures: per object", box=None, pad_edge=False)
    t.add_column("object", no_wrap=True)
    for h in ("observed", "frames used", "dropped", "disagreement (RGB)", "uv"):
        t.add_column(h, justify="right", no_wrap=True)
    for name, o in man["objects"].items():
        d = o["disagreement_rgb"]
        t.add_row(name, f"{o['observed_share']:.0%}", f"{o['frames_used']}/{o['frames_given']}",
                  str(len(o["frames_dropped"])), "-" if d is None else f"{d:.1f}", o["uv"])
    return t
