# EKF-SLAM: one Gaussian over the pose and the landmarks seen so far, per env.
defaults:
  - /schema/localiser/ekf_slam@_here_
  - _self_
