# YCB-Video 021_bleach_cleanser (class 12; BOP ycbv obj_id 12). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 021_bleach_cleanser
id: 12
mesh:
  - 021_bleach_cleanser/textured_simple.obj
  - 021_bleach_cleanser/textured.obj
physics: {mass: 1.131, friction: 0.8}
material: {color: [0.9, 0.9, 0.88], roughness: 0.4, specular: 0.1}  # untextured meshes
upright: {up: "+z"}  # how people set it down: stands on its bottom, cap up (z is its 251 mm height)
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
