# The paper's cases, with lost meaning the localiser's own belief is too wide (its largest position
# std above max_position_std), not too few landmarks in view; optionally a goal confidence.
defaults:
  - /schema/reward/belief@_here_
  - _self_

_target_: failsafe_nav.transforms.BeliefReward
