defaults:
  - /schema/map/islands@_here_
  - _self_
