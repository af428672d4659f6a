defaults:
  - /schema/map/inlet@_here_
  - _self_
