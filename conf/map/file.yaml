defaults:
  - file_schema
  - _self_

# path: landmarks: [[x, y], ...], optional start: [x, y, heading], goal: [x, y],
# bounds: [xmin, ymin, xmax, ymax]. Example: conf/map/examples/two_rooms.yaml
path: ""
