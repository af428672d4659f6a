# Rerun .rrd recordings of the first evaluation episodes: `rerun recordings/episode_000.rrd`.
defaults:
  - default_schema
  - _self_

backend: rerun
