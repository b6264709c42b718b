# YCB-Video 052_extra_large_clamp (class 20; BOP ycbv obj_id 20), in the YCB-Video model frame
# (m): flat in xy, lying along x: the closed jaw loop at -x, the pivot near x = -10 mm, the
# spread handles at +x. `centered` coordinates (from the bounds centre, (0.4, 10.4, -0.2) mm)
# fit BOP ycbv as well. Checked on the real YCB-Video mesh
# (docs/previews/052_extra_large_clamp.png) and by tests/test_ycbv_parts.py.
name: 052_extra_large_clamp
id: 20
mesh:
  - 052_extra_large_clamp/textured_simple.obj
  - 052_extra_large_clamp/textured.obj
physics: {mass: 0.202, friction: 0.8}
material: {color: [0.9, 0.45, 0.1], roughness: 0.45, specular: 0.08}  # untextured meshes
upright: {up: "+z"}  # how people set it down: lies flat as scanned (z its 36 mm thickness)
parts:
  - name: handle
    id: 1
    affordance: wrap-grasp
    # the spread handles: x > -10 mm in the YCB-Video frame
    select: {coords: centered, halfspace: {axis: x, above: -0.0104}}
  - name: jaws
    id: 2
    affordance: clamp
    select: rest
