defaults:
  - /schema/map/scatter@_here_
  - _self_

_target_: failsafe_nav.sim.maps.ScatterMap
