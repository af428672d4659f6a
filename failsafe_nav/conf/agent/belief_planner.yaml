# ORACLE: a belief-space planner on the true map. Candidate coastal routes (several blind costs, each
# also forced to either side), scored by the covariance an EKF-SLAM with the run's noise would have
# along them; the robot follows the one with the highest predicted arrival probability at the goal.
# No training: python -m failsafe_nav.evaluate agent=belief_planner localiser=ekf_slam arm=belief_stop
defaults:
  - /schema/agent/belief_planner@_here_
  - /localiser@predictor: ekf_slam
  - _self_

_target_: failsafe_nav.agents.belief_planner.BeliefSpacePlanner
linear_velocities: ${env.linear_velocities}
angular_velocities: ${env.angular_velocities}
dt: ${env.dt}
visibility_range: ${env.sensor_range}
min_landmarks: ${reward.min_landmarks}
goal_tolerance: ${reward.goal_tolerance}
max_route_steps: ${env.max_steps}
