defaults:
  - dead_reckoning_schema
  - _self_
