# YCB-Video 051_large_clamp (class 19; BOP ycbv obj_id 19), in the YCB-Video model frame (m):
# flat in xy, lying along y: the closed jaw loop at -y, the pivot near y = -10 mm, the two
# spread handles at +y. `centered` coordinates (from the bounds centre, (-10.5, 2.0, 0.5) mm)
# fit BOP ycbv as well. Checked on the real YCB-Video mesh
# (docs/previews/051_large_clamp.png) and by tests/test_ycbv_parts.py.
name: 051_large_clamp
id: 19
mesh:
  - 051_large_clamp/textured_simple.obj
  - 051_large_clamp/textured.obj
symmetry: {type: none}
physics: {mass: 0.125, friction: 0.8}
material: {color: [0.9, 0.45, 0.1], roughness: 0.45, specular: 0.08}  # untextured meshes
upright: {up: "+z"}  # how people set it down: lies flat as scanned (z its 39 mm thickness)
parts:
  - name: handle
    id: 1
    affordance: wrap-grasp
    # the spread handles: y > -10 mm in the YCB-Video frame
    select: {coords: centered, halfspace: {axis: y, above: -0.012}}
  - name: jaws
    id: 2
    affordance: clamp
    select: rest
