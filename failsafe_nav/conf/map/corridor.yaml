defaults:
  - /schema/map/corridor@_here_
  - _self_
