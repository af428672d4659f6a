defaults:
  - clusters_schema
  - _self_
