defaults:
  - /schema/logger/default@_here_
  - _self_

backend: csv
