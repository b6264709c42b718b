# YCB-Video 010_potted_meat_can (class 9; BOP ycbv obj_id 9). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 010_potted_meat_can
id: 9
mesh:
  - 010_potted_meat_can/textured_simple.obj
  - 010_potted_meat_can/textured.obj
  - YcbPottedMeatCan/textured_simple_reoriented.obj
physics: {mass: 0.37, friction: 0.8}
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
