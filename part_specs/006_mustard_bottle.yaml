# YCB-Video 006_mustard_bottle (class 5; BOP ycbv obj_id 5). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 006_mustard_bottle
id: 5
mesh:
  - 006_mustard_bottle/textured_simple.obj
  - 006_mustard_bottle/textured.obj
  - YcbMustardBottle/textured_simple_reoriented.obj
physics: {mass: 0.603, friction: 0.8}
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
