# YCB-Video 019_pitcher_base (class 11; BOP ycbv obj_id 11), in the YCB-Video model frame (m):
# upright (opening +z, rim at z = 96 mm), the body a cylinder of radius ~58 mm about the
# vertical axis through (-13.3, -13.4) mm, the handle toward azimuth +45 deg (+x+y, out to
# 105 mm from the axis), the spout toward -135 deg at the top. `centered` coordinates (from the
# bounds centre, (-5.3, -5.9, -25.6) mm): the axis is at (-8.0, -7.5) mm, the rim at z = 121.6
# mm. Checked on the real YCB-Video mesh (../shared/data/ycbv_real/models; closed at the
# top, no inner wall) by tests/test_ycbv_parts.py.
name: 019_pitcher_base
id: 11
mesh:
  - 019_pitcher_base/textured_simple.obj
  - 019_pitcher_base/textured.obj
physics: {mass: 0.178, friction: 0.8}
material: {color: [0.2, 0.4, 0.75], roughness: 0.4, specular: 0.1}  # untextured meshes
upright: {up: "+z"}  # how people set it down: stands on its bottom, opening up (+z)
names: ["pitcher", "jug"]
parts:
  - name: handle
    id: 1
    affordance: grasp
    # beyond the body (64 mm from the axis) on the +45 deg side: 40 mm past the axis along
    # (0.7071, 0.7071, 0)
    select: {coords: centered,
             cylinder: {axis: [0, 0, 1], point: [-0.008, -0.0075, 0], radius: [0.064, null]},
             halfspace: {direction: [0.7071, 0.7071, 0], above: 0.029}}
  - name: interior
    id: 2
    affordance: contain
    # within the body, facing the centre of the opening
    select: {coords: centered, cylinder: {axis: [0, 0, 1], point: [-0.008, -0.0075, 0],
                                          radius: [null, 0.060]},
             facing: [-0.008, -0.0075, 0.1216]}
  - name: body
    id: 3
    affordance: wrap-grasp
    select: rest
