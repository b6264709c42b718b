# YCB-Video 010_potted_meat_can (class 9; BOP ycbv obj_id 9). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 010_potted_meat_can
id: 9
mesh:
  - 010_potted_meat_can/textured_simple.obj
  - 010_potted_meat_can/textured.obj
  # the pybullet YCB mesh, rotated 35 deg against the YCB-Video frame: moved into it
  - path: YcbPottedMeatCan/textured_simple_reoriented.obj
    T_obj_mesh: [0.820641, -0.571397, -0.0073, 0.003938, 0.571333, 0.820666, -0.009214,
                 -0.010854, 0.011256, 0.003391, 0.999931, -0.000054, 0, 0, 0, 1]
physics: {mass: 0.37, friction: 0.8}
material: {color: [0.25, 0.35, 0.65], roughness: 0.35, specular: 0.3}  # untextured meshes
upright: {up: "+z"}  # how people set it down: stands on its bottom (z is its 84 mm height)
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
