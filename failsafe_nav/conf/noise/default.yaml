# @package env.motion_noise
# The simulator's odometry noise as env.motion_noise sets it (0.05 m/s, 0.05 rad/s); every
# localiser assumes the simulator's noise unless told otherwise, so this group moves both.
