# The route-choice training mix: the four default generators plus two families whose straight
# line loses the landmarks for a while (strait, inlet; half their scenes offer a route that keeps
# landmarks in view). islands stays out: the held-out family, evaluated with eval.maps.
defaults:
  - mixed
  - /map/scatter@components.scatter
  - /map/clusters@components.clusters
  - /map/perimeter@components.perimeter
  - /map/corridor@components.corridor
  - /map/strait@components.strait
  - /map/inlet@components.inlet
  - _self_

weights: {scatter: 1.0, clusters: 1.0, perimeter: 1.0, corridor: 1.0, strait: 2.0, inlet: 2.0}
