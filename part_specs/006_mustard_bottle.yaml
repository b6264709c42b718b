# YCB-Video 006_mustard_bottle (class 5; BOP ycbv obj_id 5). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 006_mustard_bottle
id: 5
mesh:
  - 006_mustard_bottle/textured_simple.obj
  - 006_mustard_bottle/textured.obj
  # the pybullet YCB mesh, rotated 28 deg against the YCB-Video frame: moved into it
  - path: YcbMustardBottle/textured_simple_reoriented.obj
    T_obj_mesh: [0.886683, 0.462355, 0.004649, -0.002038, -0.462376, 0.886665, 0.00587,
                 0.007325, -0.001407, -0.007354, 0.999972, -0.00001, 0, 0, 0, 1]
physics: {mass: 0.603, friction: 0.8}
material: {color: [0.92, 0.78, 0.1], roughness: 0.35, specular: 0.1}  # untextured meshes
upright: {up: "+z"}  # how people set it down: stands on its bottom, cap up (z is its 191 mm height)
names: ["mustard bottle", "bottle"]
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
