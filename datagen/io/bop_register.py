"""A datagen BOP tree registered in a bop_toolkit checkout, so that its scripts
(calc_gt_info.py, enumerate_test_targets.py, vis_poses.py, eval_calc_errors.py,
eval_calc_scores.py, eval_bop19_pose.py) accept it by name.

bop_toolkit knows only the datasets its `dataset_params.py` lists (object ids, symmetric
ids, scene ids, image size per dataset, by hand). `register` appends one block to that file
which wraps get_model_params and get_split_params for the dataset's name: model params
from the tree's models_info.json, split params as for a classic BOP layout (LM's, its paths
moved to the tree) with the scene ids found on disk, for every split and split type (PBR
included: the toolkit otherwise forces scene ids 0-49 for `*_pbr`). Running it again
replaces the block; removing the block undoes it."""

from __future__ import annotations

import re
from pathlib import Path

from datagen.errors import InputError
from datagen.io.bop import load_models_info
from datagen.limits import check_image_size
from datagen.paths import atomic_write_text, read_json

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
        scenes.setdefault(gt.parent.parent.name, []).append(int(gt.parent.name))
    if not scenes:
        raise InputError("no <split>/<scene>/scene_gt.json in this tree", tree)
    return {"name": name, "obj_ids": obj_ids, "sym_ids": sym,
            "scenes": {k: sorted(v) for k, v in scenes.items()},
            "im_size": (width, height)}


def register(tree: Path, toolkit: Path) -> Path:
    """Append (or replace) the registration of `tree` in bop_toolkit's dataset_params.py
    (`toolkit`: a checkout, its bop_toolkit_lib folder, or the file); return the file."""
    toolkit = Path(toolkit)
    for cand in (toolkit, toolkit / "dataset_params.py",
                 toolkit / "bop_toolkit_lib" / "dataset_params.py"):
        if cand.is_file() and cand.name == "dataset_params.py":
            path = cand
            break
    else:
        raise InputError("no bop_toolkit_lib/dataset_params.py here: give the bop_toolkit "
                         "checkout (or its installed bop_toolkit_lib folder)", toolkit)
    reg = registration(tree)
    text = path.read_text(encoding="utf-8")
    begin, end = BEGIN.format(name=reg["name"]), END.format(name=reg["name"])
    if begin in text:  # replace the earlier registration
        a = text.index(begin)
        b = text.index(end, a) + len(end)
        text = text[:a].rstrip("\n") + "\n" + text[b:].lstrip("\n")
    block = _BLOCK.format(begin=begin, end=end, ident=reg["name"], name=reg["name"],
                          obj_ids=reg["obj_ids"], sym_ids=reg["sym_ids"],
                          scenes=reg["scenes"], im_size=reg["im_size"])
    new = text.rstrip("\n") + "\n" + block
    try:  # the file, with the block, is valid Python (a broken checkout is not edited)
        compile(new, str(path), "exec")
    except SyntaxError as e:
        raise InputError(f"this dataset_params.py does not parse (line {e.lineno}): is it "
                         "bop_toolkit's?", path) from None
    atomic_write_text(path, new)
    return path


