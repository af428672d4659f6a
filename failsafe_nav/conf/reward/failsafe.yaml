# The paper's equation (3): r_lost when fewer than min_landmarks are visible.
defaults:
  - /schema/reward/failsafe@_here_
  - _self_

_target_: failsafe_nav.transforms.FailsafeReward
