# No recordings.
defaults:
  - /schema/recorder/default@_here_
  - _self_

backend: none
episodes: 0
