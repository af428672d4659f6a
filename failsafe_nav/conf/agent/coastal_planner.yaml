# ORACLE: plans on the true map (path length + blind_cost per m that sees < min_landmarks landmarks)
# and follows the plan from the believed pose. No training: python -m failsafe_nav.evaluate agent=coastal_planner
defaults:
  - /schema/agent/coastal_planner@_here_
  - _self_

_target_: failsafe_nav.agents.planner.CoastalPlanner
linear_velocities: ${env.linear_velocities}
angular_velocities: ${env.angular_velocities}
dt: ${env.dt}
visibility_range: ${env.sensor_range}
min_landmarks: ${reward.min_landmarks}
