# @package _global_
# A safety lever (issue 40): each step with a landmark in view nearer than 2 m costs 10 per metre
# inside (reward.clearance_cost; a collision is at 1 m, so a graze costs 10 a step, about four
# steps' progress).
reward:
  clearance_cost: 10.0
  clearance: 2.0
