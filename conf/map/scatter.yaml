defaults:
  - scatter_schema
  - _self_
