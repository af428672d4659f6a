defaults:
  - /schema/localiser/ground_truth@_here_
  - _self_

_target_: failsafe_nav.localisation.GroundTruthLocaliser
