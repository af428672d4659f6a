# @package env.motion_noise
# 7x the default odometry noise, about PythonRobotics' FastSLAM scripts (20 deg/s of yaw-rate noise).
v_std: 0.35
w_std: 0.35
