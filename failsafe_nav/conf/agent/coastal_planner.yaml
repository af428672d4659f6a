# ORACLE: plans on the true map (path length + blind_cost per m that sees < min_landmarks landmarks)
# and follows the plan from the believed pose. No training: python -m failsafe_nav.evaluate agent=coastal_planner
defaults:
  - /schema/agent/coastal_planner@_here_
  - _self_
