defaults:
  - perimeter_schema
  - _self_
