defaults:
  - default_schema
  - _self_

backend: tensorboard
