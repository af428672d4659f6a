defaults:
  - /schema/train/default@_here_
  - _self_
