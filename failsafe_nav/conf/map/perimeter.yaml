defaults:
  - /schema/map/perimeter@_here_
  - _self_
