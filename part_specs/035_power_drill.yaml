# YCB-Video 035_power_drill (class 15; BOP ycbv obj_id 15), in the YCB-Video model frame (m):
# lying in xy, the housing along x at the top (y 15..73 mm), the chuck at -x (x < -65 mm),
# the grip below the housing (y -80..12 mm, x 6..53 mm), the battery at the bottom (y < -85).
# Selectors in `centered` coordinates (metres from the centre of the model's bounds,
# (-9.1, -20.9, 2.1) mm in the YCB-Video frame): the same numbers fit BOP ycbv, whose model
# is the YCB-Video one in mm moved to that centre. Checked on the real YCB-Video mesh
# (docs/previews/035_power_drill.png) and by tests/test_ycbv_parts.py on its points.xyz.
name: 035_power_drill
id: 15
mesh:
  - 035_power_drill/textured_simple.obj
  - 035_power_drill/textured.obj
  # the pybullet YCB mesh is rotated against the YCB-Video frame (158 deg): moved into it
  - path: YcbPowerDrill/textured_simple_reoriented.obj
    T_obj_mesh: [-0.848794, -0.528714, -0.003206, 0.015827, -0.002936, -0.00135, 0.999995,
                 -0.110889, -0.528715, 0.848799, -0.000408, -0.012088, 0, 0, 0, 1]
physics: {mass: 0.895, friction: 0.8}
material: {color: [0.1, 0.45, 0.45], roughness: 0.45, specular: 0.1}  # untextured meshes
upright: {up: "+y"}  # how people set it down: stands on its battery: the grip points to -y below the housing
names: ["power drill", "drill"]
parts:
  - name: bit
    id: 1
    affordance: screw
    # the chuck: x < -62 mm, y > 15 mm in the YCB-Video frame
    select: {coords: centered, box: {max: [-0.053, null, null], min: [null, 0.036, null]}}
  - name: handle
    id: 2
    affordance: grasp
    # the grip and trigger: -80 <= y <= 12 mm, x >= -30 mm
    select: {coords: centered, box: {min: [-0.021, -0.059, null], max: [null, 0.033, null]}}
  - name: body
    id: 3
    affordance: support
    select: rest
