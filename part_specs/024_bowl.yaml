# YCB-Video 024_bowl (class 13; BOP ycbv obj_id 13). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
# Frame-independent: the inside of the bowl lies deeper than the wall inside the convex hull.
name: 024_bowl
id: 13
mesh:
  - 024_bowl/textured_simple.obj
  - 024_bowl/textured.obj
symmetry: {type: continuous, axis: [0, 0, 1]}
physics: {mass: 0.147, friction: 0.8}
parts:
  - name: inside
    id: 1
    affordance: contain
    select: {hull_depth: {min: 0.003}}
  - name: outside
    id: 2
    affordance: wrap-grasp
    select: rest
