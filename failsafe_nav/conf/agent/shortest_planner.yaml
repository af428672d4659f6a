# ORACLE: the coastal planner without its localisability cost: the shortest collision-free path.
defaults:
  - /schema/agent/coastal_planner@_here_
  - _self_

name: shortest_planner
blind_cost: 0.0
