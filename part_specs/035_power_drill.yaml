# YCB-Video 035_power_drill (class 15; BOP ycbv obj_id 15). Mesh: the YCB-Video model, found under a
# dataset's models folder (--models); the pybullet YCB mesh as a fallback where one exists.
# Checked on ../shared/data/ycb_meshes/YcbPowerDrill (docs/previews/035_power_drill.png): upright,
# battery at -z, chuck towards +x+y. The YCB-Video model frame is assumed to match up to a
# translation; check with --models <YCB-Video>/models.
name: 035_power_drill
id: 15
mesh:
  - 035_power_drill/textured_simple.obj
  - 035_power_drill/textured.obj
  - YcbPowerDrill/textured_simple_reoriented.obj
physics: {mass: 0.895, friction: 0.8}
parts:
  - name: bit
    id: 1
    affordance: screw
    select: {box: {min: [0.72, 0.62, 0.6]}}
  - name: handle
    id: 2
    affordance: grasp
    select: {box: {min: [null, null, 0.2], max: [null, null, 0.6]}}
  - name: body
    id: 3
    affordance: support
    select: rest
