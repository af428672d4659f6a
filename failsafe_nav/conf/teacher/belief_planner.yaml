# DAgger from the belief-space planner (agents/belief_planner.py), as teacher/coastal_planner.
defaults:
  - /schema/teacher/belief_planner@_here_
  - /agent@policy: belief_planner
  - _self_

_target_: failsafe_nav.training.teacher.Teacher
name: belief_planner
# the per-cell follower, as teacher/coastal_planner says why
policy:
  smooth_field: false
