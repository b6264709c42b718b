# YCB-Video 061_foam_brick (class 21; BOP ycbv obj_id 21). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 061_foam_brick
id: 21
mesh:
  - 061_foam_brick/textured_simple.obj
  - 061_foam_brick/textured.obj
  # the pybullet YCB mesh, rotated 19 deg against the YCB-Video frame: moved into it
  - path: YcbFoamBrick/textured_simple_reoriented.obj
    T_obj_mesh: [0.947487, -0.316531, -0.045575, 0.008851, 0.317616, 0.948034, 0.018762,
                 0.004998, 0.037268, -0.032252, 0.998784, 0.000305, 0, 0, 0, 1]
physics: {mass: 0.028, friction: 0.8}
material: {color: [0.8, 0.3, 0.3], roughness: 0.9, specular: 0.01}  # untextured meshes
parts:
  - name: body
    id: 1
    affordance: support
    select: rest
