defaults:
  - /schema/map/perimeter@_here_
  - _self_

_target_: failsafe_nav.sim.maps.PerimeterMap
