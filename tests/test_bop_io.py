"""io/bop's readers and writers in pairs (as bop_toolkit's inout): what a writer saves, the
reader gives back; what a reader refuses, it names."""

from __future__ import annotations

import json

import numpy as np
import pytest

from datagen.errors import InputError
from datagen.geometry.se3 import R_from_euler_deg, make_T
from datagen.io import bop


def _R_t_mm(T: np.ndarray) -> tuple[list[float], list[float]]:
    return T[:3, :3].reshape(-1).tolist(), (T[:3, 3] * 1000.0).tolist()


def test_scene_files_and_models_info_round_trip(tmp_path):
    K = np.array([[600.0, 0, 319.5], [0, 610.0, 239.5], [0, 0, 1]])
    T_cw = make_T(R_from_euler_deg((10, -20, 30)), [0.1, -0.2, 0.8])
    T_co = [make_T(R_from_euler_deg((5 * k, 40, -k)), [0.01 * k, 0.02, 0.6]) for k in range(3)]
    cams, gts, infos = {}, {}, {}
    for im in (0, 2, 10):  # keys sort as numbers, not as text
        R, t = _R_t_mm(T_cw)
        cams[im] = {"cam_K": K.reshape(-1).tolist(), "depth_scale": 0.1, "cam_R_w2c": R,
                    "cam_t_w2c": t}
        gts[im] = [{"obj_id": 101 + k, "cam_R_m2c": _R_t_mm(T)[0], "cam_t_m2c": _R_t_mm(T)[1]}
                   for k, T in enumerate(T_co)]
        infos[im] = [{"visib_fract": 0.25 * k} for k in range(3)]
    sd = tmp_path / "train" / "000000"
    paths = [bop.save_scene_file(sd, name, data) for name, data in (
        ("scene_camera", cams), ("scene_gt", gts), ("scene_gt_info", infos))]
    assert [p.name for p in paths] == ["scene_camera.json", "scene_gt.json",
                                       "scene_gt_info.json"]
    got_cams = bop.load_scene_camera(paths[0])
    assert sorted(got_cams) == [0, 2, 10]
    np.testing.assert_allclose(got_cams[2].K, K)
    assert got_cams[2].depth_scale == 0.1
    np.testing.assert_allclose(got_cams[10].T_cam_world, T_cw, atol=1e-12)
    got_gt = bop.load_scene_gt(paths[1])
    assert [g.obj_id for g in got_gt[0]] == [101, 102, 103]
    for g, T in zip(got_gt[10], T_co, strict=True):
        np.testing.assert_allclose(g.T_cam_obj, T, atol=1e-12)
    assert [e["visib_fract"] for e in bop.load_scene_gt_info(paths[2])[2]] == [0, 0.25, 0.5]
    assert bop.bop_splits(tmp_path) == ["train"] and bop.is_bop(tmp_path)
    info = {7: {"diameter": 12.5}, 101: {"diameter": 80.0}}
    [p] = bop.save_models_info(tmp_path, info)
    assert bop.load_models_info(p) == info


@pytest.mark.parametrize("name, data, message", [
    ("scene_camera", {"0": {"cam_K": [0] * 9}}, "no positive focal lengths"),
    ("scene_camera", {"0": {"cam_K": [1, 0, 0, 0, 1, 0, 0, 0, 1], "depth_scale": -1}},
     "depth_scale must be > 0"),
    ("scene_camera", {"x": {}}, "'x' is not an image id"),
    ("scene_camera", {"²": {}}, "is not an image id"),  # a digit to isdigit, not to int
    ("scene_gt", {"0": [{"obj_id": "1"}]}, "obj_id must be an integer"),
    ("scene_gt", {"0": [{"obj_id": 1, "cam_R_m2c": [1] * 9, "cam_t_m2c": [0, 0, 0]}]},
     "image 0 gt 0"),
    ("scene_gt", {"0": {"obj_id": 1}}, "expected a list of ground-truth objects"),
    ("scene_gt_info", {"0": [{"visib_fract": "high"}]}, "visib_fract must be a finite"),
])
def test_the_readers_refuse_broken_entries_naming_image_and_entry(tmp_path, name, data,
                                                                 message):
    p = tmp_path / f"{name}.json"
    p.write_text(json.dumps(data))
    load = {"scene_camera": bop.load_scene_camera, "scene_gt": bop.load_scene_gt,
            "scene_gt_info": bop.load_scene_gt_info}[name]
    with pytest.raises(InputError, match=message) as e:
        load(p)
    assert str(p) in e.value.line()
