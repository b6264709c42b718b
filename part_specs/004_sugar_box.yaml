# YCB-Video 004_sugar_box (class 3; BOP ycbv obj_id 3). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 004_sugar_box
id: 3
mesh:
  - 004_sugar_box/textured_simple.obj
  - 004_sugar_box/textured.obj
physics: {mass: 0.514, friction: 0.8}
material: {color: [0.9, 0.85, 0.55], roughness: 0.7, specular: 0.04}  # untextured meshes
upright: {up: "+z"}  # how people set it down: stands on its small end (z is its 176 mm height)
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
