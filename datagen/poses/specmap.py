"""Which part spec describes which dataset object, and loading the dataset's own meshes.

YCB-Video objects are named by class (classes.txt) and map to the spec of the same `name`.
BOP objects are numbered; obj_id maps to a spec name by `--id-map FILE`, else by the table
shipped for the dataset (datagen/data/bop_ids.yaml, keyed by the dataset folder's name), else
to the spec whose `id` equals the obj_id.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from datagen.errors import InputError
from datagen.io.coco import CatalogEntry
from datagen.io.readers import Reader
from datagen.paths import read_yaml
from datagen.specs.load import ObjectModel, find_specs, load_mesh, load_object, resolve_mesh
from datagen.specs.schema import ObjectSpec, read_spec

BOP_TABLE = Path(__file__).resolve().parent.parent / "data" / "bop_ids.yaml"
#: object-frame selectors are refused when the spec's own mesh and the dataset's model have
#: bounding-box centres further apart than this (metres): the split would land elsewhere
FRAME_OFFSET_TOL = 0.001


def _read_map(path: Path) -> dict[int, str]:
    raw = read_yaml(path, "id map file") or {}
    if not isinstance(raw, dict) or not all(
            isinstance(k, int) and not isinstance(k, bool) and isinstance(v, str)
            for k, v in raw.items()):
        raise InputError("id map must be a YAML mapping obj_id (an integer): spec name", path)
    return dict(raw)


def shipped_table(dataset_name: str) -> dict[int, str]:
    raw = yaml.safe_load(BOP_TABLE.read_text()) or {}
    return {int(k): str(v) for k, v in (raw.get(dataset_name) or {}).items()}


@dataclass
class SpecIndex:
    """All specs of a folder, and the dataset-object -> spec mapping."""

    folder: Path
    layout: str
    dataset_name: str = ""
    id_map: Path | None = None
    by_name: dict[str, tuple[Path, ObjectSpec]] = field(init=False, default_factory=dict)
    table: dict[int, str] = field(init=False, default_factory=dict)
    table_source: str = field(init=False, default="")

    def __post_init__(self) -> None:
        for p in find_specs(self.folder):
            spec = read_spec(p)
            self.by_name[spec.name] = (p, spec)
        if not self.by_name:
            raise InputError("no part specs (*.yaml) found", self.folder)
        if self.layout == "bop":
            if self.id_map is not None:
                self.table, self.table_source = _read_map(self.id_map), str(self.id_map)
            elif shipped_table(self.dataset_name):
                self.table = shipped_table(self.dataset_name)
                self.table_source = f"datagen/data/bop_ids.yaml:{self.dataset_name}"
            else:
                self.table_source = "spec id"
                for name, (p, spec) in sorted(self.by_name.items()):
                    if spec.id in self.table:
                        raise InputError(f"specs {self.table[spec.id]!r} and {name!r} share id "
                                         f"{spec.id}: BOP obj_ids cannot be mapped by spec id; "
                                         "pass --id-map", p)
                    self.table[spec.id] = name

    def spec_for(self, key: str) -> tuple[Path, ObjectSpec]:
        if self.layout == "bop":
            oid = int(key)
            name = self.table.get(oid)
            if name is None:
                raise InputError(f"BOP obj_id {oid} has no part spec (mapping: "
                                 f"{self.table_source}); add a spec or an --id-map entry",
                                 self.folder)
        else:
            name = key
        if name not in self.by_name:
            raise InputError(f"no part spec named {name!r} (for dataset object {key!r})",
                             self.folder)
        return self.by_name[name]

    def digest(self) -> str:
        h = hashlib.sha256()
        for name, (p, _) in sorted(self.by_name.items()):
            h.update(name.encode())
            h.update(p.read_bytes())
        h.update(repr(sorted(self.table.items())).encode())
        return h.hexdigest()[:16]

    def catalog(self, keys: list[str] | None = None) -> list[CatalogEntry]:
        """Categories: the specs the dataset's objects map to (every spec if keys is None)."""
        specs: dict[int, ObjectSpec] = {}
        names = [self.spec_for(k)[1].name for k in keys] if keys is not None else \
            list(self.by_name)
        for n in names:
            s = self.by_name[n][1]
            specs[s.id] = s
        return [CatalogEntry(s.id, s.name,
                             tuple((p.id, p.name, p.affordance_id) for p in s.parts))
                for _, s in sorted(specs.items())]


def _uses_object_coords(spec: ObjectSpec) -> bool:
    return any(p.select.coords == "object" and not p.select.rest and p.select.mesh is None
               for p in spec.parts)


@dataclass
class ModelCache:
    """Dataset models split by their specs, loaded on first use (one per worker context)."""

    index: SpecIndex
    reader: Reader
    _models: dict[str, ObjectModel] = field(init=False, default_factory=dict)

    def get(self, key: str) -> ObjectModel:
        """The spec for dataset object `key`, split on the dataset's own mesh (the one its
        poses refer to)."""
        if key not in self._models:
            self._models[key] = load_dataset_model(self.index, self.reader, key)
        return self._models[key]


def load_dataset_model(index: SpecIndex, reader: Reader, key: str) -> ObjectModel:
    """The spec for `key`, split on the dataset's own mesh (the one its poses refer to)."""
    spec_path, spec = index.spec_for(key)
    ref = reader.model(key)
    # labels only (no RGB): the meshes' texture images are not loaded
    model = load_object(spec_path, mesh_override=ref.mesh, scale_override=ref.scale,
                        textures=False)
    if _uses_object_coords(spec):
        try:
            own = resolve_mesh(spec, spec_path)
        except InputError:
            own = None
        if own is not None and own.resolve() != ref.mesh.resolve():
            centre_own = _bounds_centre(own, spec.scale)
            offset = model.mesh.bounds.mean(axis=0) - centre_own
            if np.linalg.norm(offset) > FRAME_OFFSET_TOL:
                raise InputError(
                    f"uses object-frame selectors written for {own.name}, but the dataset "
                    f"model {ref.mesh.name} is offset by {np.round(offset * 1000, 1).tolist()} "
                    "mm: the part split would be wrong; use normalized selectors", spec_path)
    return model


def _bounds_centre(mesh_path: Path, scale: float) -> np.ndarray:
    """The centre of a mesh's bounds (metres), cached by the file's bytes: only the frame
    check above needs the spec's own mesh, and parsing it costs more than the check."""
    import hashlib
    import json

    from datagen.paths import atomic_write_text, cache_dir

    key = hashlib.sha256(Path(mesh_path).read_bytes()).hexdigest() + f"-{float(scale)!r}"
    path = cache_dir() / "bounds" / f"{key}.json"
    try:
        return np.asarray(json.loads(path.read_text()), float)
    except (OSError, ValueError):
        pass
    centre = load_mesh(mesh_path, scale).bounds.mean(axis=0)
    try:
        atomic_write_text(path, json.dumps([float(v) for v in centre]))
    except OSError:
        pass
    return np.asarray(centre, float)
