defaults:
  - /schema/map/inlet@_here_
  - _self_

_target_: failsafe_nav.sim.maps.InletMap
sensor_range: ${env.sensor_range}
