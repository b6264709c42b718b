# YCB-Video 024_bowl (class 13; BOP ycbv obj_id 13), in the YCB-Video model frame (m): upright,
# opening +z, rim at z = 30 mm, axis through (0.1, -1.0) mm. `centered` coordinates (from the
# bounds centre, (0.2, -0.8, 3.0) mm): the axis at (-0.1, -0.2) mm, the rim at z = 27 mm. The
# inside faces the centre of the opening; the outside faces away from it. Checked on the real
# YCB-Video mesh (bottom 1 mm thick: inner floor contain, outer bottom wrap-grasp) by
# tests/test_ycbv_parts.py.
name: 024_bowl
id: 13
mesh:
  - 024_bowl/textured_simple.obj
  - 024_bowl/textured.obj
symmetry: {type: continuous, axis: [0, 0, 1]}
physics: {mass: 0.147, friction: 0.8}
material: {color: [0.75, 0.15, 0.12], roughness: 0.4, specular: 0.1}  # untextured meshes
upright: {up: "+z"}  # how people set it down: stands on its foot, opening up (+z)
names: ["bowl"]
parts:
  - name: inside
    id: 1
    affordance: contain
    select: {coords: centered, facing: [-0.0001, -0.0002, 0.027]}
  - name: outside
    id: 2
    affordance: wrap-grasp
    select: rest
