# @package env.world
# The world the filters assume: the exact unicycle arc, no wheel bias, no false returns.
integration: exact
speed_bias_std: 0.0
outlier_rate: 0.0
