# YCB-Video 036_wood_block (class 16; BOP ycbv obj_id 16). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 036_wood_block
id: 16
mesh:
  - 036_wood_block/textured_simple.obj
  - 036_wood_block/textured.obj
physics: {mass: 0.729, friction: 0.8}
material: {color: [0.8, 0.65, 0.45], roughness: 0.8, specular: 0.02}  # untextured meshes
upright: {up: "+z"}  # how people set it down: stands on its square end (z is its 206 mm length)
parts:
  - name: body
    id: 1
    affordance: support
    select: rest
