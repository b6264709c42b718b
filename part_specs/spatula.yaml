# ARL AffPose spatula: handle and neck (grasp), flat blade (support).
name: spatula
id: 102
mesh: tools/spatula.obj
description: procedural spatula, handle along +x, blade in the xy plane at the high-x end
symmetry: {type: discrete, transforms: [[1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]]}  # 180 deg about x
physics: {mass: 0.08, friction: 0.6}
upright: {up: "+z"}  # how people set it down: lies flat (meshes/make_meshes.py: long axis x, z up)
names: ["spatula", "turner"]
parts:
  - name: handle
    id: 1
    affordance: grasp
    color: [0.15, 0.15, 0.15]
    select: {halfspace: {axis: x, below: 0.666768}}  # x = 0.0551 m
  - name: blade
    id: 2
    affordance: support
    color: [0.75, 0.75, 0.78]
    select: rest
