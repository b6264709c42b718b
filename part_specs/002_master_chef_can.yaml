# YCB-Video 002_master_chef_can (class 1; BOP ycbv obj_id 1). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 002_master_chef_can
id: 1
mesh:
  - 002_master_chef_can/textured_simple.obj
  - 002_master_chef_can/textured.obj
  # the pybullet YCB mesh, rotated 0 deg against the YCB-Video frame: moved into it
  - path: YcbMasterChefCan/textured_simple_reoriented.obj
    T_obj_mesh: [0.999999, 0.001389, 0.000001, 0.006995, -0.001389, 0.999999, 0.00019,
                 -0.01403, -0.000001, -0.00019, 1, 0.000002, 0, 0, 0, 1]
symmetry: {type: continuous, axis: [0, 0, 1], offset: [-1.3, 0.5, 0]}  # the can axis, fitted to the YCB-Video model
physics: {mass: 0.414, friction: 0.8}
material: {color: [0.2, 0.35, 0.6], roughness: 0.35, specular: 0.3}  # untextured meshes
upright: {up: "+z"}  # how people set it down: stands on its bottom (the can axis is z)
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
