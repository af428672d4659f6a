# @package _global_
# The belief-aware fail-safe: lost = the localiser's own belief too wide (reward=belief), arrival
# only when the belief makes it at least as likely as not (goal_confidence 0.5: the best of
# 0.5-0.95 for the ground-truth policy under EKF-SLAM, docs/failsafe.md), and the policy sees the
# belief's spread (env.observe_uncertainty).
defaults:
  - override /reward: belief
reward:
  goal_confidence: 0.5
env:
  observe_uncertainty: true
