# YCB-Video 005_tomato_soup_can (class 4; BOP ycbv obj_id 4). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 005_tomato_soup_can
id: 4
mesh:
  - 005_tomato_soup_can/textured_simple.obj
  - 005_tomato_soup_can/textured.obj
  # the pybullet YCB mesh, rotated 0 deg against the YCB-Video frame: moved into it
  - path: YcbTomatoSoupCan/textured_simple_reoriented.obj
    T_obj_mesh: [0.999998, -0.001593, -0.000147, -0.004986, 0.001593, 0.999998, -0.000191,
                 -0.006024, 0.000147, 0.000192, 1, -0.000987, 0, 0, 0, 1]
symmetry: {type: continuous, axis: [0, 0, 1], offset: [-0.5, 2.1, 0]}  # the can axis, fitted to the YCB-Video model
physics: {mass: 0.349, friction: 0.8}
material: {color: [0.75, 0.12, 0.1], roughness: 0.35, specular: 0.3}  # untextured meshes
upright: {up: "+z"}  # how people set it down: stands on its bottom (the can axis is z)
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
