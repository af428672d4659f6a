# @package _global_
# The paper's fail-safe reward: r_lost when fewer than reward.min_landmarks landmarks are in view.
defaults:
  - override /reward: failsafe
