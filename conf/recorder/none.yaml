# No recordings.
defaults:
  - default_schema
  - _self_

backend: none
episodes: 0
