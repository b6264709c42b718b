# ARL AffPose wooden spoon: handle (grasp), bowl (scoop).
name: wooden_spoon
id: 103
mesh: tools/wooden_spoon.obj
description: procedural wooden spoon, handle along +x, bowl at the high-x end
symmetry: {type: discrete, transforms: [[1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]]}  # 180 deg about x
physics: {mass: 0.05, friction: 0.7}
upright: {up: "+z"}  # how people set it down: lies flat (meshes/make_meshes.py: long axis x, z up)
names: ["wooden spoon", "spoon"]
parts:
  - name: handle
    id: 1
    affordance: grasp
    color: [0.78, 0.60, 0.38]
    select: {halfspace: {axis: x, below: 0.758442}}  # x = 0.075 m
  - name: bowl
    id: 2
    affordance: scoop
    color: [0.70, 0.52, 0.30]
    select: rest
