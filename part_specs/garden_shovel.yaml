# ARL AffPose garden shovel (hand trowel): handle and neck (grasp), blade (scoop).
name: garden_shovel
id: 105
mesh: tools/garden_shovel.obj
description: procedural hand trowel, handle along +x, dished blade at the high-x end
physics: {mass: 0.25, friction: 0.7}
upright: {up: "+z"}  # how people set it down: lies flat (meshes/make_meshes.py: long axis x, z up)
names: ["garden shovel", "trowel", "shovel"]
parts:
  - name: handle
    id: 1
    affordance: grasp
    color: [0.20, 0.50, 0.25]
    select: {halfspace: {axis: x, below: 0.548710}}  # x = 0.0151 m
  - name: blade
    id: 2
    affordance: scoop
    color: [0.62, 0.62, 0.66]
    select: rest
