"""A YCB-Video or BOP dataset opened for parts-from-poses: the job's configuration, the frames
it labels (`--frames`), and the spec index and split models, each read once per process
for the same files (the checks before a run, its setup, later runs in the same process)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from datagen.errors import InputError
from datagen.io.coco import CatalogEntry
from datagen.io.readers import FrameRef, Reader, YcbvReader, open_reader
from datagen.poses.specmap import SpecIndex, load_dataset_model
from datagen.specs.load import ObjectModel, find_specs


class PfpConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=False)

    dataset: str  # absolute path
    layout: Literal["auto", "ycbv", "bop"] = "auto"
    split: str = ""
    specs: str  # absolute path of the specs folder
    id_map: str = ""
    frames: str = ""  # selection (see select_frames); "" = all
    depth_test_mm: float | None = Field(15.0, ge=0, le=10_000)
    ycbv_compat: bool = False
    #: rays: labels by ray casting (no RGB needed; the default); render: pybullet
    labeler: Literal["rays", "render"] = "rays"
    renderer: Literal["auto", "egl", "tiny"] = "auto"  # for labeler "render"
    contiguous_ids: bool = False  # objects.json category ids 1..C (object_id: the spec id)


def select_frames(refs: list[FrameRef], text: str) -> list[FrameRef]:
    """`text`: comma-separated items, each an index, a Python range `a:b[:step]` into the
    frame list, or a frame key such as `0048/000001`. Order and duplicates follow the list."""
    if not text:
        return refs
    by_key = {r.key: i for i, r in enumerate(refs)}
    chosen: set[int] = set()
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        try:
            if "/" in item:
                if item not in by_key:
                    raise InputError(f"--frames: no frame {item!r} in the dataset")
                chosen.add(by_key[item])
            elif ":" in item:
                bits = [int(b) if b else None for b in item.split(":")]
                if len(bits) > 3:
                    raise ValueError
                chosen.update(range(len(refs))[slice(*bits)])
            else:
                i = int(item)
                if not -len(refs) <= i < len(refs):
                    raise InputError(f"--frames: index {i} outside 0..{len(refs) - 1}")
                chosen.add(i % len(refs))
        except ValueError:
            raise InputError(f"--frames: cannot parse {item!r} (use indices, a:b[:step] or "
                             "NNNN/NNNNNN keys)") from None
    if not chosen:
        raise InputError(f"--frames {text!r} selects no frames")
    return [refs[i] for i in sorted(chosen)]


#: the -meta.mat fields labels are made of (--ycbv-compat copies the whole file)
LABEL_MAT_FIELDS = ("poses", "cls_indexes", "intrinsic_matrix", "factor_depth")


def open_dataset(cfg: PfpConfig) -> Reader:
    reader = open_reader(Path(cfg.dataset), cfg.layout, cfg.split)
    if isinstance(reader, YcbvReader) and not cfg.ycbv_compat:
        reader.mat_fields = LABEL_MAT_FIELDS
    return reader


#: spec indices and split models this process has loaded, by the stat of the files they are
#: made of: the checks before a run, its setup and each later run in the same process (tests,
#: benches) read and split each once
_INDICES: dict[tuple, SpecIndex] = {}
_MODELS: dict[tuple, ObjectModel] = {}


def _stat(p: Path) -> tuple:
    st = p.stat()
    return str(p), st.st_mtime_ns, st.st_size, st.st_ino


def spec_index(folder: Path, layout: str, dataset_name: str, id_map: Path | None
               ) -> SpecIndex:
    """SpecIndex(...), once per process for the same spec (and id map) files."""
    key = (layout, dataset_name, *(_stat(p) for p in find_specs(folder)),
           _stat(id_map) if id_map else None)
    if key not in _INDICES:
        if len(_INDICES) > 8:
            _INDICES.clear()
        _INDICES[key] = SpecIndex(folder, layout, dataset_name, id_map)
    return _INDICES[key]


@dataclass
class Models:
    """Dataset models split by their specs, loaded on first use, once per process for the
    same spec and mesh files."""

    index: SpecIndex
    reader: Reader

    def get(self, key: str) -> ObjectModel:
        spec_path, _ = self.index.spec_for(key)
        ref = self.reader.model(key)
        k = (_stat(spec_path), _stat(ref.mesh), ref.scale)
        if k not in _MODELS:
            if len(_MODELS) > 64:
                _MODELS.clear()
            _MODELS[k] = load_dataset_model(self.index, self.reader, key)
        return _MODELS[k]


def prepare(cfg: PfpConfig) -> tuple[Reader, list[FrameRef], SpecIndex]:
    reader = open_dataset(cfg)
    frames = select_frames(reader.frames(), cfg.frames)
    index = spec_index(Path(cfg.specs), reader.layout, Path(cfg.dataset).resolve().name,
                       Path(cfg.id_map) if cfg.id_map else None)
    return reader, frames, index


def dataset_catalog(reader: Reader, index: SpecIndex) -> list[CatalogEntry]:
    """COCO categories: every dataset object (classes.txt / models_info.json) with a spec,
    so category ids do not depend on which frames are processed."""
    return index.catalog([k for k in reader.object_keys() if has_spec(index, k)])


def has_spec(index: SpecIndex, key: str) -> bool:
    try:
        index.spec_for(key)
    except InputError:
        return False
    return True
