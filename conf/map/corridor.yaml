defaults:
  - corridor_schema
  - _self_
