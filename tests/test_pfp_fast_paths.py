"""parts-from-poses' fast paths write what the plain paths write, byte for byte: a model split
now or read back from the cache, the 1-worker pipeline (frame i + 1 read while frame i is
labelled) or one frame after the other, the .mat's label fields alone or the whole file; and
a labelling run that reads its models from the cache imports neither trimesh nor
scipy.spatial (their imports were most of its start-up)."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from datagen.jobs import parts_from_poses as J
from datagen.jobs.sample_dataset import make_sample
from datagen.run.runner import LocalBackend

SPECS = Path(__file__).resolve().parent.parent / "part_specs"


class OneByOne:
    """The local backend in this process, but not a LocalBackend: no read-ahead."""

    def run(self, job, indices, tick):  # noqa: ANN001, ANN201
        LocalBackend(1).run(job, indices, tick)


def tree(out: Path) -> dict[str, str]:
    """Digest of every file under `out` (links by their target), but the run lock."""
    res = {}
    for p in sorted(out.rglob("*")):
        if p.is_dir() or p.name == "lock":
            continue
        res[str(p.relative_to(out))] = (str(p.readlink()) if p.is_symlink() else
                                        hashlib.sha256(p.read_bytes()).hexdigest())
    return res


def run(ds: Path, out: Path, backend=None, **kw) -> dict[str, str]:  # noqa: ANN001
    cfg = J.PfpConfig(dataset=str(ds), specs=str(SPECS), **kw)
    J.run_parts_from_poses(cfg, out, backend=backend)
    return tree(out)


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    root = tmp_path_factory.mktemp("fast")
    make_sample(root / "ycbv", "ycbv", scenes=2, frames_per_scene=3, seed=5)
    make_sample(root / "bop", "bop", scenes=2, frames_per_scene=3, seed=5)
    return root


@pytest.mark.parametrize("layout", ["ycbv", "bop"])
def test_fast_paths_write_the_same_bytes(datasets, layout, tmp_path, monkeypatch):
    monkeypatch.setenv("DATAGEN_CACHE", str(tmp_path / "cache"))
    J._MODELS.clear()  # split now, into the empty cache
    ds = datasets / layout
    cold = run(ds, tmp_path / "cold")
    assert len(list((tmp_path / "cache" / "models").glob("*.pkl"))) > 0
    J._MODELS.clear()  # read back from the cache
    warm = run(ds, tmp_path / "warm")
    plain = run(ds, tmp_path / "plain", backend=OneByOne())
    assert len(cold) > 20 and cold == warm == plain
    if layout == "ycbv":  # the whole .mat (copied by --ycbv-compat) and the label fields
        compat = run(ds, tmp_path / "compat", ycbv_compat=True)
        config = {"dataset.json", ".done/config.json", ".done/complete"}  # (ycbv_compat)
        assert {k: v for k, v in compat.items() if k in cold and k not in config} == \
            {k: v for k, v in cold.items() if k not in config}


def test_a_labelling_run_imports_neither_trimesh_nor_scipy_spatial(datasets, tmp_path):
    code = ("import sys, json; from datagen.jobs.parts_from_poses import PfpConfig, "
            "run_parts_from_poses; "
            f"run_parts_from_poses(PfpConfig(dataset={str(datasets / 'ycbv')!r}, "
            f"specs={str(SPECS)!r}), sys.argv[1]); "
            "print(json.dumps([m for m in ('trimesh', 'scipy.spatial') if m in sys.modules]))")
    env = {"DATAGEN_CACHE": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}
    first = subprocess.run([sys.executable, "-c", code, str(tmp_path / "a")], env=env,
                           capture_output=True, text=True, check=True)
    assert "trimesh" in json.loads(first.stdout.splitlines()[-1])  # split: trimesh's job
    again = subprocess.run([sys.executable, "-c", code, str(tmp_path / "b")], env=env,
                           capture_output=True, text=True, check=True)
    assert json.loads(again.stdout.splitlines()[-1]) == []
    assert tree(tmp_path / "a") == tree(tmp_path / "b")
