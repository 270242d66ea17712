# Scenario 2 at the paper's vision-loop period of 200 ms (Section 6.2). Same robot and plant as
# scene.yaml. At this period the LTV prediction over one sample is coarse and the model's stiff
# Stribeck friction destabilises it on low-friction plants: the MPC assumes no friction at all
# (the disturbance estimate absorbs it), weighs the LQR cost-to-go at the horizon's end, and its
# estimator trusts the model less (acceleration noise). Over the issue-8 mismatch box no plant
# diverges (README); the previous settings (Q x 2 of the paper's, R 0.3, acceleration noise 5,
# model friction) lost 121 of 264.
extends: scene.yaml
name: powercube-2dof-200ms
description: PowerCube 2-DOF, controller period 200 ms
control:
  dt: 0.2
  horizon: 10
  Q: [200, 200, 0.2, 0.2]
  R: [0.1, 0.1]
  model_friction_scale: 0.0
  estimator:
    acceleration_noise: 1.0
    velocity_noise: 0.04         # [rad/s] tuned with it (scene.yaml trusts the velocity steps less at 20 ms)
