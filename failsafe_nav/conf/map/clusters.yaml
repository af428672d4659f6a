defaults:
  - /schema/map/clusters@_here_
  - _self_
