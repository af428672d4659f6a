# ORACLE: the coastal planner without its localisability cost: the shortest collision-free path.
defaults:
  - coastal_planner
  - _self_

name: shortest_planner
blind_cost: 0.0
