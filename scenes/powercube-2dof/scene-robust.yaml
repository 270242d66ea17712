# The default scene's controller made robust to the plant-mismatch box of issue 8 (payload
# 0..1.5 kg, friction x0.6..1.6, motor constant x0.85..1.1, joint offsets +-0.2 deg, io delay
# 0..5 ms), found with `armop sweep`: the MPC's prediction and estimator assume 0.6 x the model's
# friction (it no longer counts on damping a greasy joint lacks; the disturbance estimate absorbs
# the rest on a stiff one) and weigh joint velocities 30 x more (damping in the cost instead).
# Over 200 plants + the 64 corners no run diverges (the default scene loses 91 of them on
# scenario 2); see the README's sweep table. Not yet the default: its worst case is 8 mm on
# scenario 2 and 31 mm on scenario 1, where issue 8 asks for 5 mm.
extends: scene.yaml
name: powercube-2dof-robust
description: PowerCube 2-DOF, MPC tuned for robustness over the mismatch box
control:
  Q: [10000, 10000, 300, 300]
  model_friction_scale: 0.6
