"""parts-from-poses' fast paths write what the plain paths write, byte for byte: a model split
now or read back from the cache, the 1-worker pipeline (frame i + 1 read while frame i is
labelled) or one frame after the other, the .mat's label fields alone or the whole file; and
a labelling run that reads its models from the cache imports neither trimesh nor
scipy.spatial (their imports were most of its start-up)."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import types
from pathlib import Path

import pytest

from datagen.jobs import parts_from_poses as J
from datagen.jobs.sample_dataset import make_sample
from datagen.poses import dataset as D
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
    D._MODELS.clear()  # split now, into the empty cache
    ds = datasets / layout
    cold = run(ds, tmp_path / "cold")
    assert len(list((tmp_path / "cache" / "models").glob("*.pkl"))) > 0
    D._MODELS.clear()  # read back from the cache
    warm = run(ds, tmp_path / "warm")
    plain = run(ds, tmp_path / "plain", backend=OneByOne())
    assert len(cold) > 20 and cold == warm == plain
    if layout == "ycbv":  # the whole .mat (copied by --ycbv-compat) and the label fields
        compat = run(ds, tmp_path / "compat", ycbv_compat=True)
        config = {"dataset.json", ".done/config.json", ".done/complete"}  # (ycbv_compat)
        assert {k: v for k, v in compat.items() if k in cold and k not in config} == \
            {k: v for k, v in cold.items() if k not in config}


def test_a_labelling_run_imports_neither_trimesh_nor_scipy_spatial(datasets, tmp_path):
    """(nor open3d's web viewer: dash and plotly)"""
    code = ("import sys, json; from datagen.jobs.parts_from_poses import PfpConfig, "
            "run_parts_from_poses; "
            f"run_parts_from_poses(PfpConfig(dataset={str(datasets / 'ycbv')!r}, "
            f"specs={str(SPECS)!r}), sys.argv[1]); "
            "print(json.dumps([m for m in ('trimesh', 'scipy.spatial', 'dash', 'plotly') "
            "if m in sys.modules]))")
    env = {"DATAGEN_CACHE": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"}
    first = subprocess.run([sys.executable, "-c", code, str(tmp_path / "a")], env=env,
                           capture_output=True, text=True, check=True)
    assert "trimesh" in json.loads(first.stdout.splitlines()[-1])  # split: trimesh's job
    again = subprocess.run([sys.executable, "-c", code, str(tmp_path / "b")], env=env,
                           capture_output=True, text=True, check=True)
    assert json.loads(again.stdout.splitlines()[-1]) == []
    assert tree(tmp_path / "a") == tree(tmp_path / "b")


def test_digests_by_stat_are_of_the_bytes_and_follow_a_rewrite(tmp_path, monkeypatch):
    """A content digest read back by stat is the digest of the bytes; a file rewritten to
    the same size and given back its old modification time is hashed anew (its change
    time moved), in this process and in the next (the memory memo cleared)."""
    from datagen import paths

    monkeypatch.setenv("DATAGEN_CACHE", str(tmp_path / "cache"))
    files = [tmp_path / "a.obj", tmp_path / "b.obj"]
    files[0].write_bytes(b"v 0 0 0\n" * 100)
    files[1].write_bytes(b"v 1 1 1\n" * 100)

    def direct() -> str:
        h = hashlib.sha256()
        for p in files:
            h.update(str(p).encode())
            h.update(p.read_bytes())
        return h.hexdigest()[:16]

    before = paths.files_digest(files, content=True)
    assert before == direct() and len(list((tmp_path / "cache" / "digests").iterdir())) == 1
    paths._STAT_DIGESTS.clear()
    assert paths.files_digest(files, content=True) == before  # read back from the cache
    kept = next((tmp_path / "cache" / "digests").iterdir())
    for junk in (b"", b"\xff\xfe", before[:5].encode(), b"not a digest at all!"):
        kept.write_bytes(junk)  # truncated or foreign: hashed anew, and rewritten
        paths._STAT_DIGESTS.clear()
        assert paths.files_digest(files, content=True) == before
        assert kept.read_text() == before
    st = files[1].stat()
    files[1].write_bytes(b"v 2 2 2\n" * 100)  # the same size
    os.utime(files[1], ns=(st.st_atime_ns, st.st_mtime_ns))  # and the same mtime
    after = paths.files_digest(files, content=True)
    assert after == direct() != before
    paths._STAT_DIGESTS.clear()
    assert paths.files_digest(files, content=True) == after
    # the same files by another name: their digest hashes the name, so it is its own
    monkeypatch.chdir(tmp_path)
    other = [Path(p.name) for p in files]
    h = hashlib.sha256()
    for p in other:
        h.update(str(p).encode())
        h.update(p.read_bytes())
    assert paths.files_digest(other, content=True) == h.hexdigest()[:16] != after


def test_open3d_loads_without_its_web_viewer_until_that_is_called():
    """datagen.o3d.load: open3d whole, dash and plotly only once draw_plotly's module is
    used (its functions then the real ones)."""
    code = ("import sys, numpy as np; from datagen.o3d import load; o3d = load(); "
            "a = [m in sys.modules for m in ('dash', 'plotly')]; "
            "s = o3d.t.geometry.RaycastingScene(); "
            "pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.zeros((3, 3)))); "
            "fig = o3d.visualization.get_plotly_fig([pc]); "
            "real = sys.modules['open3d.visualization.draw_plotly']; "
            "print(a, [m in sys.modules for m in ('dash', 'plotly')], type(fig).__name__, "
            "o3d.visualization.draw_plotly is real.draw_plotly)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["[False,", "False]", "[True,", "True]", "Figure", "True"]


def test_a_ctrl_c_during_the_open3d_import_is_raised_once_it_is_done(monkeypatch):
    """open3d's import turns a KeyboardInterrupt into `ImportError: initialization failed`
    and leaves the library half set up (the process then exits with code 1 and a page of
    memory statistics); `load` holds a Ctrl-C during the import and raises it after, so the
    command prints its one abort line. Without one the import is as before, and the
    placeholder modules and the SIGINT handler are as they were either way."""
    import signal as sig

    from datagen import o3d

    done = []

    def imported(name):
        os.kill(os.getpid(), sig.SIGINT)  # Ctrl-C half way through the import
        done.append(name)
        return types.SimpleNamespace(__name__=name)

    handler = sig.getsignal(sig.SIGINT)
    for name in ("open3d", *o3d._PLACEHOLDERS):  # (other tests may have imported plotly)
        monkeypatch.delitem(sys.modules, name, raising=False)
    monkeypatch.setattr(o3d.importlib, "import_module", imported)
    with pytest.raises(KeyboardInterrupt):
        o3d.load()
    assert done == ["open3d"] and sig.getsignal(sig.SIGINT) is handler
    assert not any(n in sys.modules for n in o3d._PLACEHOLDERS)
    monkeypatch.setattr(o3d.importlib, "import_module", lambda name: types.SimpleNamespace())
    assert isinstance(o3d.load(), types.SimpleNamespace)
