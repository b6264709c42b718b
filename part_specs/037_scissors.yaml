# YCB-Video 037_scissors (class 17; BOP ycbv obj_id 17). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
# Checked on ../shared/data/ycb_meshes/YcbScissors (docs/previews/037_scissors.png): flat in xy,
# finger loops at low x, blades at high x. The YCB-Video model frame is assumed to match up to a
# translation; check with --models <YCB-Video>/models.
name: 037_scissors
id: 17
mesh:
  - 037_scissors/textured_simple.obj
  - 037_scissors/textured.obj
  - YcbScissors/textured_simple_reoriented.obj
physics: {mass: 0.082, friction: 0.8}
parts:
  - name: handles
    id: 1
    affordance: grasp
    select: {halfspace: {axis: x, below: 0.52}}
  - name: blades
    id: 2
    affordance: cut
    select: rest
