"""`datagen specs check`: validate every spec; split the meshes that can be found."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from rich.console import Console
from rich.table import Table

from datagen.errors import InputError
from datagen.paths import specs_dir
from datagen.specs.load import find_specs, load_object, resolve_mesh
from datagen.specs.schema import read_spec


def check_specs(directory: Path | None, models: Sequence[Path], console: Console) -> bool:
    """True when every spec is valid and every mesh that was found splits cleanly.

    A spec whose mesh is not present (YCB-Video models are not shipped) is checked for its
    schema only and reported as such; pass `--models` to check the split too.
    """
    directory = Path(directory) if directory else specs_dir()
    paths = find_specs(directory)
    if not paths:
        raise InputError("no *.yaml specs found", directory)
    table = Table(title=f"part specs in {directory}")
    for col in ("spec", "object (id)", "mesh", "parts", "status"):
        table.add_column(col)
    ok = True
    seen_keys: dict[tuple[str, object], str] = {}
    for p in paths:
        try:
            spec = read_spec(p)
            for key, val in (("id", spec.id), ("name", spec.name)):
                if (key, val) in seen_keys:
                    raise InputError(f"object {key} {val!r} also used by "
                                     f"{seen_keys[(key, val)]}", p)
                seen_keys[(key, val)] = p.name
            try:
                resolve_mesh(spec, p, models)
            except InputError:
                table.add_row(p.name, f"{spec.name} ({spec.id})", "not found",
                              str(len(spec.parts)), "schema ok (mesh not present)")
                continue
            m = load_object(p, models)
            desc = ", ".join(f"{q.name}:{q.spec.affordance}[{len(q.face_ids)}]" for q in m.parts)
            table.add_row(p.name, f"{spec.name} ({spec.id})", m.mesh_path.name, desc,
                          "[green]ok[/green]")
        except InputError as e:
            ok = False
            table.add_row(p.name, "", "", "", f"[red]{e.problem}[/red]")
    console.print(table)
    return ok
