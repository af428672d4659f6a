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
  # under the exact arrival test (reward.arrival_test=exact), chosen on validation episodes for
  # success at <= 5% false goals (docs/route_choice.md): trained at 0.8, the default maps' validation
  # episodes gave 83.0 / 72.5 / 86.5% (seeds 0-2) against 72.5 / 63.5 / 59.5% trained at 0.3, the confidence
  # chosen under the old bound (0.3 there accepted beliefs the exact test puts at 0.57-0.75)
  goal_confidence: 0.8
