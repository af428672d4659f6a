defaults:
  - /schema/map/islands@_here_
  - _self_

_target_: failsafe_nav.sim.maps.IslandsMap
sensor_range: ${env.sensor_range}
