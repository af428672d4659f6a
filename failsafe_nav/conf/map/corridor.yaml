defaults:
  - /schema/map/corridor@_here_
  - _self_

_target_: failsafe_nav.sim.maps.CorridorMap
