# YCB-Video 009_gelatin_box (class 8; BOP ycbv obj_id 8). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 009_gelatin_box
id: 8
mesh:
  - 009_gelatin_box/textured_simple.obj
  - 009_gelatin_box/textured.obj
  # the pybullet YCB mesh, rotated 94 deg against the YCB-Video frame: moved into it
  - path: YcbGelatinBox/textured_simple_reoriented.obj
    T_obj_mesh: [0.729013, 0.658124, -0.188181, 0.002527, 0.135199, 0.131059, 0.982113,
                 -0.030501, 0.671015, -0.741416, 0.006566, -0.002218, 0, 0, 0, 1]
physics: {mass: 0.097, friction: 0.8}
material: {color: [0.8, 0.2, 0.25], roughness: 0.7, specular: 0.04}  # untextured meshes
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
