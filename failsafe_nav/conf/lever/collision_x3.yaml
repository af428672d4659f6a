# @package _global_
# A safety lever (issue 40): the collision three times as costly as the paper's -300.
reward:
  r_collision: -1000.0
