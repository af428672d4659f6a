defaults:
  - /schema/map/file@_here_
  - _self_

_target_: failsafe_nav.sim.maps.FileMap
sensor_range: ${env.sensor_range}
landmark_radius: ${env.landmark_radius}

# path: a YAML file with landmarks: [[x, y], ...], optional start: [x, y, heading], goal: [x, y],
# bounds: [xmin, ymin, xmax, ymax]. It is a file path, pkg://PACKAGE/PATH (a file inside an
# installed package), or the name of a shipped example (failsafe_nav/maps/):
# open_field, crossing, bay.
path: ""
