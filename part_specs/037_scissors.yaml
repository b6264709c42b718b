# YCB-Video 037_scissors (class 17; BOP ycbv obj_id 17), in the YCB-Video model frame (m):
# flat in xy, the blades pointing to +y (y > 15 mm), the finger loops at -y (y < -10 mm),
# the pivot in between. `centered` coordinates (from the bounds centre, (-7.1, 28.1, 0) mm in
# the YCB-Video frame) fit BOP ycbv as well. Checked on the real YCB-Video mesh
# (docs/previews/037_scissors.png) and by tests/test_ycbv_parts.py.
name: 037_scissors
id: 17
mesh:
  - 037_scissors/textured_simple.obj
  - 037_scissors/textured.obj
  - path: YcbScissors/textured_simple_reoriented.obj  # rotated 80 deg: moved into the frame
    T_obj_mesh: [0.173098, -0.984889, 0.005513, 0.0045, 0.984283, 0.173185, 0.034559,
                 0.02531, -0.034991, -0.000557, 0.999388, -0.097991, 0, 0, 0, 1]
physics: {mass: 0.082, friction: 0.8}
material: {color: [0.2, 0.25, 0.6], roughness: 0.4, specular: 0.1}  # untextured meshes
upright: {up: "+z"}  # how people set it down: lies flat as scanned (z its 16 mm thickness)
names: ["scissors"]
parts:
  - name: handles
    id: 1
    affordance: grasp
    # the loops and the pivot's lower half: y < 5 mm in the YCB-Video frame
    select: {coords: centered, halfspace: {axis: y, below: -0.023}}
  - name: blades
    id: 2
    affordance: cut
    select: rest
