# YCB-Video 008_pudding_box (class 7; BOP ycbv obj_id 7). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 008_pudding_box
id: 7
mesh:
  - 008_pudding_box/textured_simple.obj
  - 008_pudding_box/textured.obj
physics: {mass: 0.187, friction: 0.8}
material: {color: [0.55, 0.35, 0.2], roughness: 0.7, specular: 0.04}  # untextured meshes
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
