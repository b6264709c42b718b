"""`datagen bake-textures`: the objects' real print and colour, baked into texture images from
posed real RGB-D frames (a YCB-Video video, a BOP scene, a label-icp output).

source frames (poses, colour, depth, visible masks) + --models -> per object a UV layout
(the mesh's own, else xatlas) -> what each frame sees of each texel (datagen.bake.observe)
-> robust colours, per-frame gains (datagen.bake.combine) -> unseen texels filled -> --out:
a models folder in --models' layout and frame (mesh, .mtl, texture, observed mask), with
dataset.json (the report) and contact_sheet.png (real crop | the baked model, same pose).
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from datagen.bake.baker import BakeConfig, Baked, finish, gather, prepare
from datagen.bake.models import Model, load_model
from datagen.bake.objfile import files_for, write_baked
from datagen.bake.sheet import contact_sheet
from datagen.bake.sources import Frame, Source, open_source, parse_frames, pick
from datagen.bake.uvmap import check_resolution
from datagen.errors import InputError
from datagen.io.dataset import manifest_head
from datagen.io.images import write_png
from datagen.outdir import check_output_folder, check_replaceable, staged_folder
from datagen.paths import atomic_write_text

log = logging.getLogger(__name__)

#: frames used at most (spread evenly over those chosen): samples of more cost memory and
#: time for little gain
MAX_FRAMES = 60
#: files beside a YCB-Video model that travel with the baked mesh (points.xyz: the model
#: points YCB-Video's evaluation and our parts-from-poses read)
SIDE_FILES = ("points.xyz",)


class BakeTexturesConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    source: str
    models: str
    frames: str = ""
    objects: list[str] = Field(default_factory=list)
    resolution: int = 2048
    overwrite: bool = False


def run_bake_textures(cfg: BakeTexturesConfig, out: Path,
                      command: str = "datagen bake-textures") -> dict:
    res = check_resolution(cfg.resolution)
    models_dir, out = Path(cfg.models), Path(out)
    if not models_dir.is_dir():
        raise InputError("--models folder not found", models_dir)
    src = open_source(Path(cfg.source))
    check_output_folder(out, inputs=(models_dir, src.root, Path(cfg.source)),
                        datasets=(models_dir, src.root), replace=cfg.overwrite)
    if cfg.overwrite:
        check_replaceable(out)
    elif out.is_dir() and any(out.iterdir()):
        raise InputError("output folder is not empty; pass --overwrite to replace it, or "
                         "choose another --out", out)
    refs = pick(src, parse_frames(cfg.frames))
    if len(refs) > MAX_FRAMES:
        keep = np.linspace(0, len(refs) - 1, MAX_FRAMES).round().astype(int)
        log.info("%d frames chosen: baking from %d of them, evenly spread", len(refs),
                 MAX_FRAMES)
        refs = [refs[i] for i in keep]
    t0 = time.process_time()
    frames = _read_frames(src, refs)
    models, targets = _models(src, frames, models_dir, cfg.objects)
    bcfg = BakeConfig(res)
    prepared = {k: prepare(m, bcfg) for k, m in targets.items()}
    rgbs = [f.read_rgb() for f in frames]
    gather(frames, lambda i: rgbs[i], models, prepared, bcfg)
    baked = {k: finish(t, bcfg) for k, t in prepared.items()}
    cpu = time.process_time() - t0
    manifest = {**manifest_head(command, None), "config": cfg.model_dump(mode="json"),
                "source": {"path": str(src.root), "kind": src.kind,
                           "frames": [f.number for f in frames]},
                "models_from": str(models_dir),
                "objects": {b.model.name: {**b.report, **_paths(b.model)}
                            for b in baked.values()},
                "cpu_s": round(cpu, 2)}
    with staged_folder(out, replace=cfg.overwrite) as tmp:
        for b in baked.values():
            _write_object(tmp, b, models_dir, command)
        sheet = contact_sheet(frames, rgbs, models, baked)
        if sheet is not None:
            write_png(tmp / "contact_sheet.png", sheet[..., ::-1])
            manifest["contact_sheet"] = "contact_sheet.png"
        atomic_write_text(tmp / "dataset.json", json.dumps(manifest, indent=2,
                                                           sort_keys=True))
    return manifest


def _read_frames(src: Source, refs: list[tuple[int, object]]) -> list[Frame]:
    """Every chosen frame read and checked before any work (a broken one is refused)."""
    frames = []
    for _, ref in refs:
        fr = src.read(ref)
        if not fr.objects:
            raise InputError(f"frame {fr.number} has no object poses", fr.rgb)
        frames.append(fr)
    return frames


def _models(src: Source, frames: list[Frame], models_dir: Path, wanted: list[str]
            ) -> tuple[dict[str, Model], dict[str, Model]]:
    """(every object of the frames that has a mesh: they occlude; the objects to bake)."""
    keys = list(dict.fromkeys(k for f in frames for k in f.objects))
    by_name = {src.names.get(k, k): k for k in keys}
    unknown = [w for w in wanted if w not in by_name and w not in keys]
    if unknown:
        raise InputError(f"--objects {unknown[0]!r} is in none of the chosen frames (they "
                         f"show: {', '.join(by_name)})", src.root)
    chosen = {by_name.get(w, w) for w in wanted} if wanted else set(keys)
    models: dict[str, Model] = {}
    for k in keys:
        name = src.names.get(k, k)
        m = load_model(models_dir, name, src.own_models.get(k))
        if m is None and k in chosen:
            raise InputError(f"no mesh for {name!r} (looked for {name}/textured_simple.obj, "
                             f"{name}/<one mesh>, {name}.obj|.ply)", models_dir)
        if m is None and k in src.own_models:  # an occluder only: the source's own mesh
            m = load_model(src.own_models[k][0].parent, src.own_models[k][0].stem,
                           src.own_models[k])
        if m is not None:
            models[k] = m
    return models, {k: models[k] for k in keys if k in chosen}


def _paths(m: Model) -> dict:
    f = files_for(m.rel)
    return {"mesh": str(f.mesh), "texture": str(f.texture), "observed": str(f.observed),
            "from": str(m.path)}


def _write_object(out: Path, b: Baked, models_dir: Path, command: str) -> None:
    f = files_for(out / b.model.rel)
    u = b.mesh
    write_baked(f, u.vertices, u.faces, u.uv, b.texture, b.observed,
                f"baked by datagen ({command}); {b.report['observed_share']:.0%} of the "
                "surface observed")
    for name in SIDE_FILES:  # the model's other files, as the models folder had them
        p = b.model.path.parent / name
        if p.is_file() and b.model.path.parent != models_dir:
            shutil.copyfile(p, f.mesh.parent / name)
