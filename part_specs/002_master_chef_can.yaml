# YCB-Video 002_master_chef_can (class 1; BOP ycbv obj_id 1). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 002_master_chef_can
id: 1
mesh:
  - 002_master_chef_can/textured_simple.obj
  - 002_master_chef_can/textured.obj
  - YcbMasterChefCan/textured_simple_reoriented.obj
symmetry: {type: continuous, axis: [0, 0, 1]}
physics: {mass: 0.414, friction: 0.8}
parts:
  - name: body
    id: 1
    affordance: wrap-grasp
    select: rest
