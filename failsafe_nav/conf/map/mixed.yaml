# One of the generators below per env and episode (the default: every skill matters).
defaults:
  - /schema/map/mixed@_here_
  - /map/scatter@components.scatter
  - /map/clusters@components.clusters
  - /map/perimeter@components.perimeter
  - /map/corridor@components.corridor
  - _self_

_target_: failsafe_nav.sim.maps.MixedMap

weights: {scatter: 1.0, clusters: 1.0, perimeter: 1.0, corridor: 1.0}
