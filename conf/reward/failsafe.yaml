# The paper's equation (3): r_lost when fewer than min_landmarks are visible.
defaults:
  - failsafe_schema
  - _self_
