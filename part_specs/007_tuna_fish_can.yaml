# YCB-Video 007_tuna_fish_can (class 6; BOP ycbv obj_id 6). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 007_tuna_fish_can
id: 6
mesh:
  - 007_tuna_fish_can/textured_simple.obj
  - 007_tuna_fish_can/textured.obj
symmetry: {type: continuous, axis: [0, 0, 1]}
physics: {mass: 0.171, friction: 0.8}
material: {color: [0.75, 0.7, 0.45], roughness: 0.35, specular: 0.3}  # untextured meshes
upright: {up: "+z"}  # how people set it down: stands on its end (the can axis is z, 34 mm)
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
