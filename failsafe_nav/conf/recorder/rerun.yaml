# Rerun .rrd recordings of the first evaluation episodes: `rerun recordings/episode_000.rrd`.
defaults:
  - /schema/recorder/default@_here_
  - _self_

backend: rerun
