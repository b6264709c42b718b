"""A datagen BOP tree registered in a bop_toolkit checkout, so that its scripts
(calc_gt_info.py, enumerate_test_targets.py, vis_poses.py, eval_calc_errors.py,
eval_calc_scores.py, eval_bop19_pose.py) accept it by name.

bop_toolkit knows only the datasets its `dataset_params.py` lists (object ids, symmetric
ids, scene ids, image size per dataset, by hand). `register` appends one block to that file
which wraps get_model_params and get_split_params for the dataset's name: model params
from the tree's models_info.json, split params as for a classic BOP layout (LM's, its paths
moved to the tree) with the scene ids found on disk, for every split and split type (PBR
included: the toolkit otherwise forces scene ids 0-49 for `*_pbr`). Running it again
replaces the block (its markers matched whole); removing the block undoes it. The real
file is edited (through a link), under a lock, replaced atomically, and imported again to
check that the dataset resolves; else it is put back as it was."""

from __future__ import annotations

import os
import re
from pathlib import Path

from datagen.errors import InputError
from datagen.io.bop import load_models_info
from datagen.limits import check_image_size
from datagen.paths import TMP_PREFIX, read_json, read_text

BEGIN = "# >>> datagen bop-register: {name}"
END = "# <<< datagen bop-register: {name}"

_BLOCK = '''
{begin} (generated; delete this block to undo)
def _datagen_register_{ident}():
    import math
    from os.path import join

    g = globals()
    name = {name!r}
    obj_ids, symmetric_obj_ids = {obj_ids!r}, {sym_ids!r}
    scene_ids = {scenes!r}  # per split folder (split, or split_split-type)
    im_size = {im_size!r}
    base_model, base_split = g["get_model_params"], g["get_split_params"]

    def get_model_params(datasets_path, dataset_name, model_type=None):
        if dataset_name != name:
            return base_model(datasets_path, dataset_name, model_type)
        path = join(datasets_path, name, "models" + ("_" + model_type if model_type else ""))
        return {{"obj_ids": obj_ids, "symmetric_obj_ids": symmetric_obj_ids,
                "model_tpath": join(path, "obj_{{obj_id:06d}}.ply"),
                "models_info_path": join(path, "models_info.json")}}

    def get_split_params(datasets_path, dataset_name, split, split_type=None):
        if dataset_name != name:
            return base_split(datasets_path, dataset_name, split, split_type)
        p = base_split(datasets_path, "lm", split, split_type)  # a classic BOP layout
        lm, ours = join(datasets_path, "lm"), join(datasets_path, name)
        for k, v in list(p.items()):
            if isinstance(v, str) and v.startswith(lm):
                p[k] = ours + v[len(lm):]
        folder = split + ("_" + split_type if split_type else "")
        p.update(name=name, scene_ids=list(scene_ids.get(folder, [])), im_size=im_size,
                 depth_range=None, azimuth_range=(0, 2 * math.pi),
                 elev_range=(-0.5 * math.pi, 0.5 * math.pi),
                 supported_error_types=["ad", "add", "adi", "vsd", "mssd", "mspd", "cus",
                                        "proj"])
        return p

    g["get_model_params"], g["get_split_params"] = get_model_params, get_split_params


_datagen_register_{ident}()
{end}
'''


def registration(tree: Path) -> dict:
    """What bop_toolkit needs to know of a BOP tree: name, object ids, symmetric ids,
    scene ids per split folder, image size."""
    tree = Path(tree)
    name = tree.resolve().name
    if not re.fullmatch(r"[a-z0-9]+", name):
        raise InputError(f"bop_toolkit parses result file names METHOD_DATASET-SPLIT: the "
                         f"dataset folder name {name!r} must be lower-case letters and digits "
                         "only (rename the folder)", tree)
    if not (tree / "models" / "models_info.json").is_file() or \
            not (tree / "camera.json").is_file():
        raise InputError("not a BOP tree (models/models_info.json and camera.json)", tree)
    info = load_models_info(tree / "models" / "models_info.json")
    cam = read_json(tree / "camera.json", "camera.json")
    if not isinstance(cam, dict):
        raise InputError("expected a JSON object", tree / "camera.json")
    obj_ids = sorted(info)
    sym = sorted(k for k, v in info.items() if v.get("symmetries_discrete") or
                 v.get("symmetries_continuous"))
    width, height = check_image_size(cam.get("width"), cam.get("height"),
                                     str(tree / "camera.json"), "camera.json")
    scenes: dict[str, list[int]] = {}
    for gt in sorted(tree.glob("*/*/scene_gt.json")):
        split, scene = gt.parent.parent.name, gt.parent.name
        # bop_toolkit finds a scene at {scene_id:06d}: "1_0" is not scene 10, "1" not scene 1
        if not re.fullmatch(r"[0-9]{6,9}", scene, re.ASCII) or f"{int(scene):06d}" != scene:
            raise InputError(f"scene folder {scene!r} is not a BOP scene id (6 digits, e.g. "
                             "000001, as bop_toolkit's paths write it)", gt.parent)
        if not re.fullmatch(r"[A-Za-z0-9_]+", split, re.ASCII):
            raise InputError(f"split folder {split!r} is not a BOP split (letters, digits and "
                             "_, e.g. train_pbr)", gt.parent.parent)
        scenes.setdefault(split, []).append(int(scene))
    if not scenes:
        raise InputError("no <split>/<scene>/scene_gt.json in this tree", tree)
    return {"name": name, "obj_ids": obj_ids, "sym_ids": sym,
            "scenes": {k: sorted(v) for k, v in scenes.items()},
            "im_size": (width, height), "datasets_path": str(tree.resolve().parent)}


def toolkit_file(toolkit: Path) -> Path:
    """bop_toolkit's dataset_params.py in `toolkit` (a checkout, its bop_toolkit_lib folder,
    or the file), with links resolved: the real file is edited, a link to it stays one."""
    toolkit = Path(toolkit)
    for cand in (toolkit, toolkit / "dataset_params.py",
                 toolkit / "bop_toolkit_lib" / "dataset_params.py"):
        if cand.is_file() and cand.name == "dataset_params.py":
            return cand.resolve()
    raise InputError("no bop_toolkit_lib/dataset_params.py here: give the bop_toolkit "
                     "checkout (or its installed bop_toolkit_lib folder)", toolkit)


def without_blocks(text: str, name: str, path: Path) -> str:
    """`text` without every registration block of `name` (BEGIN line to END line, markers
    matched whole: `render` is not `render2`); a marker without its partner is refused."""
    begin, end = BEGIN.format(name=name), END.format(name=name)
    lines = text.splitlines(keepends=True)
    out: list[str] = []
    start = None
    for k, line in enumerate(lines):
        s = line.rstrip("\r\n").rstrip()
        if s == begin or s.startswith(begin + " "):
            if start is not None:
                raise InputError(f"the datagen block of {name!r} at line {start + 1} has no "
                                 f"end marker (another begins at line {k + 1}): mend the file "
                                 "by hand", path)
            start = k
        elif s == end:
            if start is None:
                raise InputError(f"an end marker of {name!r}'s datagen block at line {k + 1} "
                                 "has no begin marker: mend the file by hand", path)
            start = None
        elif start is None:
            out.append(line)
    if start is not None:
        raise InputError(f"the datagen block of {name!r} at line {start + 1} has no end "
                         f"marker ({end!r}): mend the file by hand", path)
    return "".join(out)


def register(tree: Path, toolkit: Path) -> Path:
    """Append (or replace) the registration of `tree` in bop_toolkit's dataset_params.py
    (`toolkit`: a checkout, its bop_toolkit_lib folder, or the file); return the file.
    The file is edited in place (through a link: the file it points to), under a lock on
    its folder (two registrations at once both land), replaced atomically; then imported
    in a fresh Python and asked for the dataset: if that fails the original is put back
    and the registration refused."""
    import fcntl

    path = toolkit_file(toolkit)
    reg = registration(tree)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)  # read, edit, write and check as one step
        original = path.read_bytes()
        text = read_text(path, "dataset_params.py")
        new = without_blocks(text, reg["name"], path).rstrip("\n") + "\n" + _block(reg)
        try:  # the file, with the block, is valid Python (a broken checkout is not edited)
            compile(new, str(path), "exec")
        except SyntaxError as e:
            raise InputError(f"this dataset_params.py does not parse (line {e.lineno}): is it "
                             "bop_toolkit's?", path) from None
        _replace(path, new.encode("utf-8"))
        try:
            problem = resolves(path, reg)
        except BaseException:  # (Ctrl-C while checking): never left half-done
            _replace(path, original)
            raise
        if problem is not None:
            _replace(path, original)
            raise InputError(f"the registered file does not answer for {reg['name']!r} "
                             f"({problem}): left as it was; is it bop_toolkit's "
                             "dataset_params.py?", path)
    finally:
        os.close(fd)  # (releases the lock)
    return path


def _block(reg: dict) -> str:
    return _BLOCK.format(begin=BEGIN.format(name=reg["name"]), end=END.format(name=reg["name"]),
                         ident=reg["name"], name=reg["name"], obj_ids=reg["obj_ids"],
                         sym_ids=reg["sym_ids"], scenes=reg["scenes"], im_size=reg["im_size"])


def _replace(path: Path, data: bytes) -> None:
    """`path`'s content swapped atomically, its permission bits kept."""
    mode = path.stat().st_mode & 0o7777
    tmp = path.with_name(f"{TMP_PREFIX}{path.name}.{os.getpid()}")
    try:
        tmp.write_bytes(data)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


#: run in a fresh Python: the edited file imported as bop_toolkit imports it, and asked for
#: the dataset by name. Modules this Python lacks (bop_toolkit's own dependencies) become
#: empty ones: the file's code runs, the registration is what is checked.
_CHECK = """
import importlib.abc, importlib.machinery, json, runpy, sys, types
path, root, reg = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
class Empty(types.ModuleType):
    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return Empty(name)
    def __call__(self, *a, **k):
        return Empty("call")
class Stubs(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, name, path=None, target=None):
        return importlib.machinery.ModuleSpec(name, self, is_package=True)
    def create_module(self, spec):
        return Empty(spec.name)
    def exec_module(self, module):
        pass
sys.path.insert(0, root)
sys.meta_path.append(Stubs())
g = runpy.run_path(path, run_name="bop_toolkit_lib.dataset_params")
m = g["get_model_params"](reg["datasets_path"], reg["name"])
assert list(m["obj_ids"]) == reg["obj_ids"], "obj_ids"
for folder, ids in reg["scenes"].items():
    split, _, kind = folder.partition("_")
    p = g["get_split_params"](reg["datasets_path"], reg["name"], split, kind or None)
    assert list(p["scene_ids"]) == ids, "scene_ids of " + folder
    assert tuple(p["im_size"]) == tuple(reg["im_size"]), "im_size"
"""


def resolves(path: Path, reg: dict) -> str | None:
    """None when dataset_params.py at `path`, imported in a fresh Python, answers for the
    registered dataset (its object ids, each split folder's scene ids, the image size);
    else what went wrong, in a few words."""
    import json
    import subprocess
    import sys

    root = path.parent.parent if path.parent.name == "bop_toolkit_lib" else path.parent
    try:
        r = subprocess.run([sys.executable, "-I", "-c", _CHECK, str(path), str(root),
                            json.dumps(reg)], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return "importing it took over 2 minutes"
    if r.returncode == 0:
        return None
    last = (r.stderr.strip().splitlines() or ["no output"])[-1]
    return last[:160]
