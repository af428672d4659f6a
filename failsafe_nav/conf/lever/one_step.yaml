# @package _global_
# A safety lever (issue 40): one-step TD targets instead of the paper's 3-step returns, whose
# bootstrapped tail can hide a collision behind two steps of progress.
agent:
  n_steps: 1
