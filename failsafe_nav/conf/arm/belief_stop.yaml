# @package _global_
# The belief-aware arm without its lost case: the belief decides only the stop (goal_confidence
# 0.5) and is observed (env.observe_uncertainty); being lost, by the belief's spread, is neither
# penalised nor terminal. Measured in docs/failsafe.md: the lost termination was what held the
# belief arm back.
defaults:
  - override /reward: belief
reward:
  goal_confidence: 0.5
  terminate_on_lost: false
  penalise_lost: false
env:
  observe_uncertainty: true
