# @package _global_
# The route-choice arm (issue 16): belief_stop plus a reward for tightening the belief,
# reward.uncertainty_factor * (sigma_{t-1} - sigma_t), a potential difference on the belief's
# largest position std that makes a route on which the spread grows less worth its extra steps.
# Both values below were chosen on validation episodes; the figures behind them are in
# docs/route_choice.md (results live in docs/, not in configs).
defaults:
  - belief_stop
  - _self_
reward:
  uncertainty_factor: 300.0
  # under the exact arrival test: the confidence that gave the most success at <= 5% false goals
  goal_confidence: 0.8
