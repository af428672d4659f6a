# Rerun .rrd recordings of the first evaluation episodes: `rerun recordings/episode_000.rrd`.
backend: rerun
