defaults:
  - /schema/localiser/ground_truth@_here_
  - _self_
