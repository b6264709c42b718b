# YCB-Video 025_mug (class 14; BOP ycbv obj_id 14). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
# Not checked on a real mesh here (none in ../shared/data). Selectors assume the handle on the +x side of the body, opening up (+z);
# check with: datagen specs preview part_specs/025_mug.yaml --models <YCB-Video>/models --out p.png
name: 025_mug
id: 14
mesh:
  - 025_mug/textured_simple.obj
  - 025_mug/textured.obj
physics: {mass: 0.118, friction: 0.8}
parts:
  - name: handle
    id: 1
    affordance: grasp
    select: {box: {min: [0.78, null, null]}}
  - name: interior
    id: 2
    affordance: contain
    select: {box: {max: [0.779, null, null]}, hull_depth: {min: 0.003}}
  - name: body
    id: 3
    affordance: wrap-grasp
    select: rest
