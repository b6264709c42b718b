# ARL AffPose screwdriver: handle (grasp), shaft and tip (screw).
name: screwdriver
id: 104
mesh: tools/screwdriver.obj
description: procedural screwdriver, handle at low x, shaft and tip along +x
symmetry: {type: continuous, axis: [1, 0, 0]}
physics: {mass: 0.1, friction: 0.8}
upright: {up: "+z"}  # how people set it down: lies flat (meshes/make_meshes.py: long axis x, z up)
names: ["screwdriver"]
parts:
  - name: handle
    id: 1
    affordance: grasp
    color: [0.85, 0.20, 0.15]
    select: {halfspace: {axis: x, below: 0.480788}}  # x = -0.004 m
  - name: shaft
    id: 2
    affordance: screw
    color: [0.70, 0.72, 0.75]
    select: rest
