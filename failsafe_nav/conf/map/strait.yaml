defaults:
  - /schema/map/strait@_here_
  - _self_

_target_: failsafe_nav.sim.maps.StraitMap
sensor_range: ${env.sensor_range}
