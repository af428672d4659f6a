# DAgger from the coastal planner (training/teacher.py): it labels every state the student visits,
# drives a share beta of the steps (1 -> 0 over beta_anneal_frames), and the student's imitation term
# (weight 1 -> 0 over weight_anneal_frames) sits beside its RL loss. The teacher never drives an evaluation.
defaults:
  - /schema/teacher/coastal_planner@_here_
  - /agent@policy: coastal_planner
  - _self_

_target_: failsafe_nav.training.teacher.Teacher
name: coastal_planner
