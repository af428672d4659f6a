defaults:
  - dqn_schema
  - _self_
