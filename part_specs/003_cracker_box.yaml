# YCB-Video 003_cracker_box (class 2; BOP ycbv obj_id 2). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 003_cracker_box
id: 2
mesh:
  - 003_cracker_box/textured_simple.obj
  - 003_cracker_box/textured.obj
  # the pybullet YCB mesh, rotated 0 deg against the YCB-Video frame: moved into it
  - path: YcbCrackerBox/textured_simple_reoriented.obj
    T_obj_mesh: [1, -0.000278, 0.000111, -0.030006, 0.000278, 1, -0.000496,
                 0.010072, -0.000111, 0.000495, 1, 0.000019, 0, 0, 0, 1]
physics: {mass: 0.411, friction: 0.8}
material: {color: [0.75, 0.15, 0.12], roughness: 0.7, specular: 0.04}  # untextured meshes
upright: {up: "+z"}  # how people set it down: stands on its small end (z is its 213 mm height)
names: ["cracker box", "box"]
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
