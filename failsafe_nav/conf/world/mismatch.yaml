# @package env.world
# All three departures at once: Euler motion, a 5% wheel-speed bias per episode, 5% false returns.
integration: euler
speed_bias_std: 0.05
outlier_rate: 0.05
