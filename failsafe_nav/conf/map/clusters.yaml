defaults:
  - /schema/map/clusters@_here_
  - _self_

_target_: failsafe_nav.sim.maps.ClustersMap
