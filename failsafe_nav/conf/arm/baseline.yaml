# @package _global_
# The paper's baseline: no r_lost, being lost is neither penalised nor terminal.
defaults:
  - override /reward: baseline
