defaults:
  - /schema/map/strait@_here_
  - _self_
