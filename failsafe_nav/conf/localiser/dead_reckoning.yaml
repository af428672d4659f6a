defaults:
  - /schema/localiser/dead_reckoning@_here_
  - _self_
