"""Output formats, chosen by name (`--formats coco,bop,usd`): a registry, as trimesh's
exporters are. Each format says what it writes per frame (in the worker), per scene (in the
worker) and at the merge (in the main process, from the records in item order).

The frame images every dataset has (RGB, depth, part and affordance label images, which the
COCO image entries reference) are not a format: they are always written.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from datagen.errors import InputError
from datagen.io import bop, coco
from datagen.labels.instances import InstanceLabel
from datagen.labels.records import FrameRecord
from datagen.masks import CropMask


@dataclass(frozen=True)
class FrameLabels:
    """What a per-frame writer gets: where the frame sits in the BOP tree and its labels."""

    split: str
    scene_id: int
    im_id: int
    labels: Sequence[InstanceLabel]
    #: BOP's mask_visib per instance when visibility follows BOP's depth rule (render
    #: --bop-visib-delta); None: the exact visible masks of `labels`
    bop_visib: Sequence[CropMask] | None = None


@dataclass(frozen=True)
class MergeInfo:
    """What a merge writer gets: the output root and what describes the whole run."""

    root: Path
    catalog: Sequence[coco.CatalogEntry]
    info: dict  # the COCO `info` block
    split: str
    scene_files: Sequence[str] = bop.SCENE_FILES
    contiguous_ids: bool = False  # objects.json category ids 1..C
    bop_targets: bool = False  # test_targets_bop19.json


class Merger(Protocol):
    def add(self, rec: FrameRecord) -> None: ...
    def close(self) -> list[Path]: ...


@dataclass(frozen=True)
class Format:
    name: str
    what: str
    frame: Callable[[Path, FrameLabels, Callable], None] | None = None
    scene: Callable[..., Any] | None = None
    merger: Callable[[MergeInfo], Merger] | None = None
    files: tuple[str, ...] = field(default=())  # what the merge writes, for the manifest


def _bop_frame(root: Path, f: FrameLabels, png: Callable) -> None:
    bop.write_masks(root, f.split, f.scene_id, f.im_id, f.labels, png, f.bop_visib)


def _usd_scene(root: Path, scene_id: int, models: Sequence, T_world_objs: Sequence,
               cameras: Sequence) -> None:
    from datagen.io.usd import write_scene_usd

    write_scene_usd(Path(root) / "usd" / f"{scene_id:06d}.usda", models, T_world_objs, cameras)


FORMATS: dict[str, Format] = {
    "coco": Format("coco", "coco/objects.json, parts.json, affordances.json",
                   merger=lambda m: coco.ViewsWriter(m.root, m.catalog, m.info,
                                                     contiguous_ids=m.contiguous_ids),
                   files=tuple(f"coco/{v}.json" for v in coco.VIEWS)),
    "bop": Format("bop", "mask/, mask_visib/ and the scene_*.json files of each scene",
                  frame=_bop_frame,
                  merger=lambda m: bop.SceneFilesWriter(m.root, m.split, m.scene_files,
                                                        m.bop_targets)),
    "usd": Format("usd", "usd/<scene>.usda: a USD stage per scene", scene=_usd_scene),
}


def get_formats(names: Sequence[str], allowed: Sequence[str] | None = None) -> list[Format]:
    """The formats named, in registry order; InputError for an unknown or disallowed one."""
    allowed = list(FORMATS) if allowed is None else list(allowed)
    for n in names:
        if n not in allowed:
            raise InputError(f"unknown output format {n!r} (choose from "
                             f"{', '.join(allowed)})")
    if not names:
        raise InputError(f"no output format given (choose from {', '.join(allowed)})")
    return [FORMATS[n] for n in FORMATS if n in names]
