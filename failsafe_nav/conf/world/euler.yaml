# @package env.world
# Motion integrated by forward Euler steps (straight along the heading, then turn), while the
# filters assume the exact arc: about 6 cm of disagreement per 0.25 s step at the sharpest turn.
integration: euler
speed_bias_std: 0.0
outlier_rate: 0.0
