# YCB-Video 025_mug (class 14; BOP ycbv obj_id 14), in the YCB-Video model frame (m): upright
# (opening +z, rim at z = 42 mm), the body a cylinder of radius ~40 mm about the vertical axis
# through (-3.7, 0.7) mm with a flared rim up to ~47 mm, the handle at +x (out to 70 mm from
# the axis). `centered` coordinates (from the bounds centre, (8.5, 0.7, 1.6) mm): the axis is
# at (-12.2, 0) mm, the rim at z = 40.4 mm. Checked on the real YCB-Video mesh (wall 1.2 mm
# thick: inner surface contain, outer wrap-grasp) by tests/test_ycbv_parts.py.
name: 025_mug
id: 14
mesh:
  - 025_mug/textured_simple.obj
  - 025_mug/textured.obj
physics: {mass: 0.118, friction: 0.8}
material: {color: [0.72, 0.14, 0.12], roughness: 0.35, specular: 0.1}  # untextured meshes
upright: {up: "+z"}  # how people set it down: stands on its bottom, opening up (+z)
names: ["mug", "cup"]
parts:
  - name: handle
    id: 1
    affordance: grasp
    # farther than 48 mm from the body's axis (the rim flares to 47 mm)
    select: {coords: centered, cylinder: {axis: [0, 0, 1], point: [-0.0122, 0, 0],
                                          radius: [0.048, null]}}
  - name: interior
    id: 2
    affordance: contain
    # within the body, facing the centre of the opening: inner walls and inner bottom
    select: {coords: centered, cylinder: {axis: [0, 0, 1], point: [-0.0122, 0, 0],
                                          radius: [null, 0.046]},
             facing: [-0.0122, 0, 0.040]}
  - name: body
    id: 3
    affordance: wrap-grasp
    select: rest
