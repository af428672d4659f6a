# @package _global_
# The route-choice arm (issue 16): belief_stop plus a reward for tightening the belief,
# reward.uncertainty_factor * (sigma_{t-1} - sigma_t), a potential difference on the belief's
# largest position std that makes a route on which the spread grows less worth its extra steps.
# 300 was chosen on validation episodes of map=route_mix (1 seed, 400k frames: 66.0% against 62.0%
# for 0, 61.5% for 100, and 48.0% / 58.0% for the per-step spread_cost 10 / 30; docs/route_choice.md).
defaults:
  - belief_stop
  - _self_
reward:
  uncertainty_factor: 300.0
  # chosen on validation episodes under the OC-EKF default (0.3 / 0.4 / 0.5: 58.5 / 58.0 / 48.0% at
  # seed 0): the honest filter's wider belief made 0.5 wait into timeouts (docs/estimators.md)
  goal_confidence: 0.3
