"""USD export of a rendered scene (usd-core): objects with their parts, and the cameras.

Stage: Z up, metres. `/World/Objects/<object>_<k>` is an Xform at T_world_obj with one Mesh
child per part (points in the object frame), labelled with `UsdSemantics.LabelsAPI` —
instance name "class" (the object name) and "affordance" (the part's affordance) — plus
`datagen:*` attributes (object id, part id, affordance id, T_obj_part).
`/World/Cameras/view_<v>` are `UsdGeom.Camera`s: USD cameras look down -Z with +Y up, so
their transform is T_world_cam · diag(1, -1, -1, 1) of our OpenCV camera; focal length and
apertures come from K with a pixel pitch of 1e-3 scene units (any pitch gives the same
projection), and the aperture offsets carry the principal point.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from datagen.geometry.camera import GL_FROM_CV, Camera
from datagen.paths import TMP_PREFIX
from datagen.specs.affordances import affordance_names
from datagen.specs.load import ObjectModel

PIXEL_PITCH = 1e-3  # scene units (tenths of, for USD's lens attributes) per pixel


def _name(text: str) -> str:
    safe = re.sub(r"[^A-Za-z0-9_]", "_", text)
    return safe if safe and not safe[0].isdigit() else f"_{safe}"


def _matrix(T: np.ndarray):  # noqa: ANN202 - Gf type
    from pxr import Gf

    return Gf.Matrix4d(np.asarray(T, dtype=float).T.tolist())  # USD: row vectors, p' = p M


def camera_attributes(cam: Camera) -> dict[str, float]:
    """USD lens attributes (tenths of a scene unit) for intrinsics K at W x H."""
    fx, fy, cx, cy = cam.K[0, 0], cam.K[1, 1], cam.K[0, 2], cam.K[1, 2]
    p = PIXEL_PITCH * 10.0
    return {"focalLength": fx * p,
            "horizontalAperture": cam.width * p,
            "verticalAperture": cam.height * p * fx / fy,
            # principal point relative to the image centre (pixel centres at integers); USD's
            # film y points up, our rows go down
            "horizontalApertureOffset": (cx + 0.5 - cam.width / 2) * p,
            "verticalApertureOffset": -(cy + 0.5 - cam.height / 2) * p * fx / fy}


def write_scene_usd(path: Path, models: Sequence[ObjectModel], T_world_objs: Sequence[np.ndarray],
                    cameras: Sequence[tuple[Camera, np.ndarray]], near: float = 0.01,
                    far: float = 10.0) -> Path:
    """Write one scene as a USD stage (`.usda` text or `.usdc`, by suffix), atomically."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdSemantics, Vt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{TMP_PREFIX}{path.name}")
    stage = Usd.Stage.CreateNew(str(tmp))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    names = affordance_names()
    for k, (m, T) in enumerate(zip(models, T_world_objs, strict=True)):
        xf = UsdGeom.Xform.Define(stage, f"/World/Objects/{_name(m.name)}_{k}")
        xf.AddTransformOp().Set(_matrix(T))
        prim = xf.GetPrim()
        prim.CreateAttribute("datagen:obj_id", Sdf.ValueTypeNames.Int).Set(m.id)
        prim.CreateAttribute("datagen:instance_id", Sdf.ValueTypeNames.Int).Set(k)
        UsdSemantics.LabelsAPI.Apply(prim, "class").CreateLabelsAttr(Vt.TokenArray([m.name]))
        for part in m.parts:
            mesh = UsdGeom.Mesh.Define(stage, f"{xf.GetPath()}/{_name(part.name)}")
            mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(
                np.asarray(part.mesh.vertices, dtype=np.float32)))
            faces = np.asarray(part.mesh.faces, dtype=np.int32)
            mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(
                np.full(len(faces), 3, dtype=np.int32)))
            mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.reshape(-1)))
            mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            colour = m.part_material_color(part.index).tolist()
            mesh.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*colour)]))
            p = mesh.GetPrim()
            aff = names[part.affordance_id]
            UsdSemantics.LabelsAPI.Apply(p, "affordance").CreateLabelsAttr(Vt.TokenArray([aff]))
            UsdSemantics.LabelsAPI.Apply(p, "class").CreateLabelsAttr(
                Vt.TokenArray([f"{m.name}/{part.name}"]))
            p.CreateAttribute("datagen:part_id", Sdf.ValueTypeNames.Int).Set(part.id)
            p.CreateAttribute("datagen:affordance_id", Sdf.ValueTypeNames.Int).Set(
                part.affordance_id)
            p.CreateAttribute("datagen:T_obj_part", Sdf.ValueTypeNames.Matrix4d).Set(
                _matrix(part.T_obj_part))
    for v, (cam, T_world_cam) in enumerate(cameras):
        c = UsdGeom.Camera.Define(stage, f"/World/Cameras/view_{v:03d}")
        c.AddTransformOp().Set(_matrix(np.asarray(T_world_cam) @ GL_FROM_CV))
        for attr, value in camera_attributes(cam).items():
            c.GetPrim().GetAttribute(attr).Set(float(value))
        c.CreateClippingRangeAttr(Gf.Vec2f(near, far))
        c.CreateProjectionAttr(UsdGeom.Tokens.perspective)
        prim = c.GetPrim()
        prim.CreateAttribute("datagen:K", Sdf.ValueTypeNames.Matrix3d).Set(
            Gf.Matrix3d(cam.K.tolist()))
        prim.CreateAttribute("datagen:resolution", Sdf.ValueTypeNames.Int2).Set(
            Gf.Vec2i(cam.width, cam.height))
    stage.GetRootLayer().Save()
    del stage
    tmp.replace(path)
    return path
