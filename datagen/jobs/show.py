"""`datagen show`: one image of an output with its labels drawn (io/overlay.py), as a PNG."""

from __future__ import annotations

from pathlib import Path

from datagen.errors import InputError
from datagen.io.images import write_png
from datagen.io.overlay import View, render_image


def write_show(out: Path, target: Path, image_id: int | None, view: View, poses: bool
               ) -> Path:
    from datagen.io.outputs import read_manifest, read_roots
    from datagen.outdir import check_output_file

    if Path(target).suffix.lower() != ".png":
        raise InputError("--out must name a .png file", target)
    # not over its images, nor those of the dataset they link to
    check_output_file(Path(target), datasets=read_roots(Path(out), read_manifest(Path(out))))
    write_png(Path(target), render_image(out, image_id, view, poses)[..., ::-1])
    return Path(target)
