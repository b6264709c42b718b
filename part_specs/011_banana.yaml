# YCB-Video 011_banana (class 10; BOP ycbv obj_id 10). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 011_banana
id: 10
mesh:
  - 011_banana/textured_simple.obj
  - 011_banana/textured.obj
  # the pybullet YCB mesh, rotated 174 deg against the YCB-Video frame: moved into it
  - path: YcbBanana/textured_simple_reoriented.obj
    T_obj_mesh: [-0.286442, -0.941388, -0.178156, 0.003864, -0.958058, 0.279759, 0.062118,
                 0.015591, -0.008637, 0.188477, -0.982039, 0.015609, 0, 0, 0, 1]
physics: {mass: 0.066, friction: 0.8}
material: {color: [0.9, 0.8, 0.25], roughness: 0.6, specular: 0.04}  # untextured meshes
upright: {up: "+z"}  # how people set it down: lies on its belly as scanned (z its 37 mm thickness)
parts:
  - name: body
    id: 1
    affordance: grasp
    select: rest
