# DAgger from the shortest-path planner (no localisability cost), as teacher/coastal_planner.
defaults:
  - /schema/teacher/shortest_planner@_here_
  - /agent@policy: shortest_planner
  - _self_

_target_: failsafe_nav.training.teacher.Teacher
name: shortest_planner
# the follower as the teacher study measured it: cost-to-go read per cell (the oracle rows read it
# bilinearly since 2026-12-21; imitating that follower, the DAgger test's 6k-frame DRQN student stayed
# at its first agreement, 0.14 -> 0.13, against 0.32 here; docs/teacher.md). teacher.policy.smooth_field=true to try it.
policy:
  smooth_field: false
