defaults:
  - default_schema
  - _self_
