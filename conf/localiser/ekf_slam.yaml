# EKF-SLAM: one Gaussian over the pose and the landmarks seen so far, per env.
defaults:
  - ekf_slam_schema
  - _self_
