# DAgger from the shortest-path planner (no localisability cost), as teacher/coastal_planner.
defaults:
  - /schema/teacher/shortest_planner@_here_
  - /agent@policy: shortest_planner
  - _self_

_target_: failsafe_nav.training.teacher.Teacher
name: shortest_planner
# the per-cell follower, as teacher/coastal_planner says why
policy:
  smooth_field: false
