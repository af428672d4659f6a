# @package env.world
# 5% of visible readings are false returns: range uniform in [0, sensor range], bearing uniform.
integration: exact
speed_bias_std: 0.0
outlier_rate: 0.05
