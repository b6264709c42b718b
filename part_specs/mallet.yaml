# ARL AffPose mallet: wooden handle (grasp) and a cylindrical head (pound).
name: mallet
id: 101
mesh: tools/mallet.obj
description: procedural mallet, handle along +x, head across y at the high-x end
symmetry: {type: discrete, transforms: [[1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1]]}  # 180 deg about x
physics: {mass: 0.35, friction: 0.8}
upright: {up: "+z"}  # how people set it down: lies flat (meshes/make_meshes.py: long axis x, z up)
names: ["mallet", "hammer"]
parts:
  - name: handle
    id: 1
    affordance: grasp
    color: [0.80, 0.62, 0.40]
    select: {halfspace: {axis: x, below: 0.795990}}  # x = 0.093 m
  - name: head
    id: 2
    affordance: pound
    color: [0.45, 0.45, 0.50]
    select: rest
