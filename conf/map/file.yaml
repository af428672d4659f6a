defaults:
  - file_schema
  - _self_

# path: landmarks: [[x, y], ...], optional start: [x, y, heading], goal: [x, y],
# bounds: [xmin, ymin, xmax, ymax]. Examples: conf/map/examples/{open_field,crossing,bay}.yaml
path: ""
