# REFERENCE, NOT PRIVILEGED: the coastal planner's cost, follower and stop on the map the robot has
# built so far (the localiser's estimated landmarks, or its own sightings under a localiser without a
# map); unseen space is free and charged as blind. It reads what a learned policy reads plus the goal
# and the arena bounds. No training: python -m failsafe_nav.evaluate agent=seen_map_planner
defaults:
  - /schema/agent/seen_map_planner@_here_
  - _self_

_target_: failsafe_nav.agents.seen_map_planner.SeenMapPlanner
linear_velocities: ${env.linear_velocities}
angular_velocities: ${env.angular_velocities}
dt: ${env.dt}
visibility_range: ${env.sensor_range}
min_landmarks: ${reward.min_landmarks}
