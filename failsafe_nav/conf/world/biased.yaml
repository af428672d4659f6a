# @package env.world
# A wheel-speed bias drawn per episode: executed v and w are 1 + b times the commanded ones,
# b ~ N(0, 0.05^2) for each, clipped to +-0.5; the odometry still reports the command.
integration: exact
speed_bias_std: 0.05
outlier_rate: 0.0
