# YCB-Video 003_cracker_box (class 2; BOP ycbv obj_id 2). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 003_cracker_box
id: 2
mesh:
  - 003_cracker_box/textured_simple.obj
  - 003_cracker_box/textured.obj
  - YcbCrackerBox/textured_simple_reoriented.obj
physics: {mass: 0.411, friction: 0.8}
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
