# YCB-Video 019_pitcher_base (class 11; BOP ycbv obj_id 11). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
# Not checked on a real mesh here (none in ../shared/data). Selectors assume the handle on the +x side of the body, opening up (+z);
# check with: datagen specs preview part_specs/019_pitcher_base.yaml --models <YCB-Video>/models --out p.png
name: 019_pitcher_base
id: 11
mesh:
  - 019_pitcher_base/textured_simple.obj
  - 019_pitcher_base/textured.obj
physics: {mass: 0.178, friction: 0.8}
parts:
  - name: handle
    id: 1
    affordance: grasp
    select: {box: {min: [0.75, null, null]}}
  - name: interior
    id: 2
    affordance: contain
    select: {box: {max: [0.749, null, null]}, hull_depth: {min: 0.005}}
  - name: body
    id: 3
    affordance: wrap-grasp
    select: rest
