defaults:
  - ground_truth_schema
  - _self_
