defaults:
  - /schema/env/default@_here_
  - _self_
