"""The import rule of docs/architecture.md: imports point down, no cycles, no private names
from another package. Parsed with `ast`, so a new upward import fails here."""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx

PACKAGE = Path(__file__).resolve().parent.parent / "datagen"

#: layer of each top-level module or package of datagen, lowest first. A module may import
#: from its own package and from lower layers only.
LAYERS: dict[str, int] = {
    "errors": 0, "paths": 0, "outdir": 0, "versions": 0, "o3d": 0, "masks": 0, "viz": 0,
    "geometry": 0, "limits": 0,
    "__init__": 0,
    "specs": 1,
    "render": 2,
    "labels": 3,
    "io": 4,
    "run": 4,
    "scene": 5, "poses": 5, "transmixup": 5, "capture": 5, "eval": 5, "refer": 5, "bake": 5,
    "validate": 5,
    "jobs": 6,
    "cli": 7, "_entry": 8, "__main__": 9,
}


def _unit(module: str) -> str:
    """'datagen.io.coco' -> 'io'."""
    return module.split(".")[1] if module.count(".") else "__init__"


def _imports(path: Path) -> list[tuple[str, list[str], int]]:
    """(imported module, names, line) of every `datagen` import in a file."""
    tree = ast.parse(path.read_text(), str(path))
    me = "datagen." + ".".join(path.relative_to(PACKAGE).with_suffix("").parts)
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names if a.name.startswith("datagen")]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:  # relative import
                base = me.split(".")[:-node.level]
                mod = ".".join(base + ([mod] if mod else []))
            if mod.startswith("datagen"):
                out.append((mod, [a.name for a in node.names], node.lineno))
    return out


def _modules() -> dict[str, Path]:
    return {"datagen." + ".".join(p.relative_to(PACKAGE).with_suffix("").parts): p
            for p in PACKAGE.rglob("*.py")}


def test_every_unit_has_a_layer():
    units = {_unit(m) for m in _modules()}
    assert units <= set(LAYERS), units - set(LAYERS)


def upward_imports(modules: dict[str, Path]) -> list[str]:
    """Imports of a unit from its own layer or above (ground-floor modules, layer 0, may use
    each other; the cycle test keeps that acyclic)."""
    bad = []
    for mod, path in modules.items():
        me = _unit(mod)
        for target, _, line in _imports(path):
            other = _unit("datagen.__init__" if target == "datagen" else target)
            if other != me and LAYERS[other] >= LAYERS[me] and LAYERS[me] > 0:
                bad.append(f"{path.relative_to(PACKAGE.parent)}:{line} {me} (layer "
                           f"{LAYERS[me]}) imports {target} (layer {LAYERS[other]})")
    return bad


def test_imports_point_down():
    bad = upward_imports(_modules())
    assert not bad, "\n".join(bad)


def test_the_rule_catches_an_upward_import(tmp_path, monkeypatch):
    """The checker itself: a labels module importing a higher layer (io) is reported."""
    fake = tmp_path / "datagen"
    (fake / "labels").mkdir(parents=True)
    (fake / "labels" / "x.py").write_text("from datagen.io.frame import write_frame\n")
    (fake / "labels" / "y.py").write_text("from datagen.masks import CropMask\n")
    monkeypatch.setattr(f"{__name__}.PACKAGE", fake)
    bad = upward_imports({"datagen.labels.x": fake / "labels" / "x.py",
                          "datagen.labels.y": fake / "labels" / "y.py"})
    assert len(bad) == 1 and "labels (layer 3) imports datagen.io.frame" in bad[0]


def test_no_private_names_from_another_unit():
    bad = []
    for mod, path in _modules().items():
        for target, names, line in _imports(path):
            if _unit(target) != _unit(mod):
                bad += [f"{path.name}:{line} {target}.{n}" for n in names
                        if n.startswith("_") and n != "__version__"]
    assert not bad, bad


def test_no_import_cycles_between_modules():
    g = nx.DiGraph()
    mods = _modules()
    for mod, path in mods.items():
        for target, names, _ in _imports(path):
            # `from datagen.io import bop` imports the module datagen.io.bop
            cands = [f"{target}.{n}" for n in names if f"{target}.{n}" in mods] or [target]
            for c in cands:
                if c in mods and c != mod and not c.endswith("__init__"):
                    g.add_edge(mod, c)
    cycles = list(nx.simple_cycles(g))
    assert not cycles, cycles


def test_job_modules_are_leaves():
    """jobs/ is one module per command, none importing another: what two commands share
    lives below (io/frame, io/overlay, labels/view, scene/world, validate/)."""
    bad = [f"{path.relative_to(PACKAGE.parent)}:{line} imports {target}"
           for mod, path in _modules().items() if mod.startswith("datagen.jobs.")
           for target, _, line in _imports(path)
           if target.startswith("datagen.jobs") and target != "datagen.jobs"]
    assert not bad, "\n".join(bad)
