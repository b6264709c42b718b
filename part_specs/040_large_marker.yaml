# YCB-Video 040_large_marker (class 18; BOP ycbv obj_id 18). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 040_large_marker
id: 18
mesh:
  - 040_large_marker/textured_simple.obj
  - 040_large_marker/textured.obj
physics: {mass: 0.016, friction: 0.8}
material: {color: [0.85, 0.85, 0.85], roughness: 0.5, specular: 0.06}  # untextured meshes
upright: {up: "+z"}  # how people set it down: lies as scanned (along y)
parts:
  - name: body
    id: 1
    affordance: grasp
    select: rest
