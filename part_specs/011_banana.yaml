# YCB-Video 011_banana (class 10; BOP ycbv obj_id 10). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 011_banana
id: 10
mesh:
  - 011_banana/textured_simple.obj
  - 011_banana/textured.obj
  - YcbBanana/textured_simple_reoriented.obj
physics: {mass: 0.066, friction: 0.8}
parts:
  - name: body
    id: 1
    affordance: grasp
    select: rest
