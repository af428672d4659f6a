# EKF-SLAM: one Gaussian over the pose and the landmarks seen so far, per env.
defaults:
  - /schema/localiser/ekf_slam@_here_
  - _self_

_target_: failsafe_nav.localisation.EKFSLAMLocaliser
dt: ${env.dt}
v_std: ${env.motion_noise.v_std}
w_std: ${env.motion_noise.w_std}
range_std: ${env.sensor_noise.range_std}
bearing_std: ${env.sensor_noise.bearing_std}
odometry_bias_std: ${env.world.speed_bias_std}
sensor_range: ${env.sensor_range}
