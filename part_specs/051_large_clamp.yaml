# YCB-Video 051_large_clamp (class 19; BOP ycbv obj_id 19). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
# Not checked on a real mesh here (none in ../shared/data). Selectors assume the long axis along x with the jaws at high x;
# check with: datagen specs preview part_specs/051_large_clamp.yaml --models <YCB-Video>/models --out p.png
name: 051_large_clamp
id: 19
mesh:
  - 051_large_clamp/textured_simple.obj
  - 051_large_clamp/textured.obj
physics: {mass: 0.125, friction: 0.8}
parts:
  - name: handle
    id: 1
    affordance: wrap-grasp
    select: {halfspace: {axis: x, below: 0.55}}
  - name: jaws
    id: 2
    affordance: clamp
    select: rest
