# @package env.motion_noise
# 3x the default odometry noise (the filters' assumed noise follows by interpolation).
v_std: 0.15
w_std: 0.15
