defaults:
  - /schema/map/scatter@_here_
  - _self_
