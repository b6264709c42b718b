# YCB-Video 061_foam_brick (class 21; BOP ycbv obj_id 21). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
name: 061_foam_brick
id: 21
mesh:
  - 061_foam_brick/textured_simple.obj
  - 061_foam_brick/textured.obj
  - YcbFoamBrick/textured_simple_reoriented.obj
physics: {mass: 0.028, friction: 0.8}
parts:
  - name: body
    id: 1
    affordance: support
    select: rest
