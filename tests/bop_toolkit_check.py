"""Read a datagen BOP tree with bop_toolkit and recompute what its scripts compute.

Run with a Python that has bop_toolkit_lib installed (it pins numpy < 2, so usually not
datagen's own environment), headless with EGL:

    EGL_PLATFORM=surfaceless python tests/bop_toolkit_check.py OUT [--delta MM] [--vis F.png]

What it does, with bop_toolkit's own functions only:
- loads camera.json (`inout.load_cam_params`), models/models_info.json and every
  models/obj_*.ply (`inout.load_ply`), each scene's scene_camera / scene_gt / scene_gt_info
  (`inout.load_scene_*`), test_targets_bop19.json when present, the depth and mask images;
- recomputes scene_gt_info as scripts/calc_gt_info.py does (a depth render 3x as wide and
  high with bop_toolkit's renderer, `visibility.estimate_visib_mask_gt` with `delta`,
  `misc.calc_2d_bbox`) and compares it with the file: bop_toolkit's renderer puts pixel
  centres at +0.5 where datagen puts them at integers (docs/formats.md), so counts agree to
  a few per cent and boxes to a pixel or two, not exactly;
- scores every GT pose against itself with `pose_error.mssd` / `mspd` under the symmetries
  of models_info (`misc.get_symmetry_transformations`): 0 when the models, units and
  symmetries are readable;
- with --vis, draws the first image's GT poses with `visualization.vis_object_poses` (what
  scripts/vis_poses.py does).

Prints one JSON line of statistics; exits 1 when a number is out of tolerance.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("EGL_PLATFORM", "surfaceless")

import numpy as np  # noqa: E402
from bop_toolkit_lib import inout, misc, pose_error, visibility  # noqa: E402
from bop_toolkit_lib.rendering import renderer  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--delta", type=float, default=None,
                    help="the output's --bop-visib-delta: visib_fract must then match "
                         "bop_toolkit's; without it (exact labels) the difference to "
                         "bop_toolkit's 15 mm rule is reported, not checked")
    ap.add_argument("--vis", type=Path)
    a = ap.parse_args()
    root = a.out
    man = json.loads((root / "dataset.json").read_text())
    split = root / man["files"]["bop_split"]
    cam = inout.load_cam_params(str(root / "camera.json"))
    w, h = cam["im_size"]
    info = inout.load_json(str(root / "models" / "models_info.json"), keys_to_int=True)
    ren = renderer.create_renderer(3 * w, 3 * h, "vispy", mode="depth")
    pts, syms = {}, {}
    for obj_id in sorted(info):
        path = root / "models" / f"obj_{obj_id:06d}.ply"
        pts[obj_id] = inout.load_ply(str(path))["pts"]
        ren.add_object(obj_id, str(path))
        syms[obj_id] = misc.get_symmetry_transformations(info[obj_id], 0.01)
    stats = {"instances": 0, "px_all_rel_err_max": 0.0, "visib_fract_err_max": 0.0,
             "bbox_obj_err_max": 0, "outside_instances": 0, "mssd_max": 0.0,
             "mspd_max": 0.0, "targets": 0, "images": 0}
    bad = []
    for sd in sorted(p for p in split.iterdir() if p.is_dir()):
        gt_all = inout.load_scene_gt(str(sd / "scene_gt.json"))
        cams = inout.load_scene_camera(str(sd / "scene_camera.json"))
        infos = inout.load_json(str(sd / "scene_gt_info.json"), keys_to_int=True)
        for im_id, gts in gt_all.items():
            stats["images"] += 1
            K = cams[im_id]["cam_K"]
            depth = inout.load_depth(str(sd / "depth" / f"{im_id:06d}.png"))
            depth = depth * cams[im_id]["depth_scale"]
            dist_im = misc.depth_im_to_dist_im_fast(depth, K)
            for k, gt in enumerate(gts):
                ours = infos[im_id][k]
                R, t = gt["cam_R_m2c"], gt["cam_t_m2c"]
                large = ren.render_object(gt["obj_id"], R, t, K[0, 0], K[1, 1],
                                          K[0, 2] + w, K[1, 2] + h)["depth"]
                d_gt = large[h:2 * h, w:2 * w]
                dist_gt = misc.depth_im_to_dist_im_fast(d_gt, K)
                visib = visibility.estimate_visib_mask_gt(dist_im, dist_gt, a.delta or 15.0,
                                                          visib_mode="bop19")
                n_all = int((large > 0).sum())
                n_vis = int(visib.sum())
                stats["instances"] += 1
                if n_all < 200:  # too small for the half-pixel shift to be a few per cent
                    continue
                if ours["bbox_obj"] != [-1, -1, -1, -1]:
                    ys, xs = (large > 0).nonzero()
                    box = misc.calc_2d_bbox(xs - w, ys - h, (w, h))
                    err = int(np.abs(np.asarray(box) - ours["bbox_obj"]).max())
                    stats["bbox_obj_err_max"] = max(stats["bbox_obj_err_max"], err)
                    x, y, bw, bh = ours["bbox_obj"]
                    stats["outside_instances"] += int(x < 0 or y < 0 or x + bw >= w or
                                                      y + bh >= h)
                    if err > 2:
                        bad.append(f"{sd.name} im {im_id} gt {k}: bbox_obj {ours['bbox_obj']}"
                                   f" vs bop_toolkit {box}")
                rel = abs(ours["px_count_all"] - n_all) / n_all
                stats["px_all_rel_err_max"] = max(stats["px_all_rel_err_max"], rel)
                if rel > 0.05:
                    bad.append(f"{sd.name} im {im_id} gt {k}: px_count_all "
                               f"{ours['px_count_all']} vs bop_toolkit {n_all}")
                dv = abs(ours["visib_fract"] - n_vis / n_all)
                stats["visib_fract_err_max"] = max(stats["visib_fract_err_max"], dv)
                if dv > 0.05 and a.delta is not None:
                    bad.append(f"{sd.name} im {im_id} gt {k}: visib_fract "
                               f"{ours['visib_fract']:.3f} vs bop_toolkit {n_vis / n_all:.3f}")
                e1 = pose_error.mssd(R, t, R, t, pts[gt["obj_id"]], syms[gt["obj_id"]])
                e2 = pose_error.mspd(R, t, R, t, K, pts[gt["obj_id"]], syms[gt["obj_id"]])
                stats["mssd_max"] = max(stats["mssd_max"], float(e1))
                stats["mspd_max"] = max(stats["mspd_max"], float(e2))
    targets = root / "test_targets_bop19.json"
    if targets.exists():
        stats["targets"] = len(inout.load_json(str(targets)))
    if a.vis:
        from bop_toolkit_lib import visualization

        sd = sorted(p for p in split.iterdir() if p.is_dir())[0]
        gt_all = inout.load_scene_gt(str(sd / "scene_gt.json"))
        cams = inout.load_scene_camera(str(sd / "scene_camera.json"))
        im_id = sorted(gt_all)[0]
        rgb_path = next((sd / "rgb").glob(f"{im_id:06d}.*"))
        rgb = inout.load_im(str(rgb_path))[:, :, :3]
        depth = inout.load_depth(str(sd / "depth" / f"{im_id:06d}.png"))
        depth = depth * cams[im_id]["depth_scale"]
        vis_ren = renderer.create_renderer(w, h, "vispy", mode="rgb+depth")
        for obj_id in sorted(info):
            vis_ren.add_object(obj_id, str(root / "models" / f"obj_{obj_id:06d}.ply"))
        poses = [{"obj_id": g["obj_id"], "R": g["cam_R_m2c"], "t": g["cam_t_m2c"],
                  "text_info": [{"name": "", "val": g["obj_id"], "fmt": ""}]}
                 for g in gt_all[im_id]]
        vis = visualization.vis_object_poses(poses, cams[im_id]["cam_K"], vis_ren, rgb=rgb,
                                             depth=depth, vis_rgb=True,
                                             vis_rgb_resolve_visib=True)
        inout.save_im(str(a.vis), vis["vis_im_rgb"])
    sys.stdout.write(json.dumps(stats) + "\n")
    for b in bad[:20]:
        sys.stderr.write(f"FAIL {b}\n")
    ok = not bad and stats["mssd_max"] < 1e-6 and stats["mspd_max"] < 1e-6
    return 0 if ok and stats["instances"] else 1


if __name__ == "__main__":
    sys.exit(main())
