# DAgger alone from the coastal planner (Ross et al. 2011): no RL loss, the imitation weight held at
# 1; the teacher still drives a share beta of the steps, falling to 0, so the student ends on its own
# state distribution.
defaults:
  - coastal_planner
  - _self_

name: coastal_planner_dagger_only
reinforcement: false
weight_end: 1.0
