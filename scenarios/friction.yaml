# Joint friction the controller does not model: 0.5 Nm Coulomb and 0.2 N m s/rad viscous per
# joint. The payload estimate absorbs part of it (biased high); tracking degrades.
base: paper.yaml
name: friction
plant:
  joint_friction: [0.5, 0.5]          # N m
  joint_damping: [0.2, 0.2]           # N m s/rad
