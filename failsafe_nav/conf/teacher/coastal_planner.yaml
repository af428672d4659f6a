# DAgger from the coastal planner (training/teacher.py): it labels every state the student visits,
# drives a share beta of the steps (1 -> 0 over beta_anneal_frames), and the student's imitation term
# (weight 1 -> 0 over weight_anneal_frames) sits beside its RL loss. The teacher never drives an evaluation.
defaults:
  - /schema/teacher/coastal_planner@_here_
  - /agent@policy: coastal_planner
  - _self_

_target_: failsafe_nav.training.teacher.Teacher
name: coastal_planner
# the follower as the teacher study measured it: cost-to-go read per cell (the oracle rows read it
# bilinearly since 2026-12-21; imitating that follower, the DAgger test's 6k-frame DRQN student stayed
# at its first agreement, 0.14 -> 0.13, against 0.32 here; docs/teacher.md). teacher.policy.smooth_field=true to try it.
policy:
  smooth_field: false
