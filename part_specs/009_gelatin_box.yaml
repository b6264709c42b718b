# YCB-Video 009_gelatin_box (class 8; BOP ycbv obj_id 8). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 009_gelatin_box
id: 8
mesh:
  - 009_gelatin_box/textured_simple.obj
  - 009_gelatin_box/textured.obj
  - YcbGelatinBox/textured_simple_reoriented.obj
physics: {mass: 0.097, friction: 0.8}
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
