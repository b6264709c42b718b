# YCB-Video 005_tomato_soup_can (class 4; BOP ycbv obj_id 4). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 005_tomato_soup_can
id: 4
mesh:
  - 005_tomato_soup_can/textured_simple.obj
  - 005_tomato_soup_can/textured.obj
  - YcbTomatoSoupCan/textured_simple_reoriented.obj
symmetry: {type: continuous, axis: [0, 0, 1]}
physics: {mass: 0.349, friction: 0.8}
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
