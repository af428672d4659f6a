# @package _global_
# Information where it is missing (issue 40): the main job (the README's first command: EKF-SLAM on
# map=route_mix, arm=belief_route, behind the action mask, 400k frames) with and without
# env.observe_map (the localiser's own landmarks beyond the sensor range, binned as the scan: what the
# information-fair planner, agent=seen_map_planner, plans on), 5 seeds each, on the route study's
# held-out episodes (its maps and the true pose), so the planners' rows are this study's references:
#   python -m failsafe_nav.train -m +experiment=map_observation_study hydra/launcher=joblib \
#     hydra.sweep.dir=multirun/map_observation_study
# The env.observe_map=false arm is the mask's 5-seed 400k row of docs/learnable_gap.md to the digit
# (seeded runs repeat exactly); add env.observe_map=false to the sweep to rerun it.
# Rerunning with the same hydra.sweep.dir continues it (finished jobs are skipped, interrupted ones resume).
defaults:
  - route_study
  - override /arm: belief_route  # the study's job as a single run too (the sweeper's arm is for its dir names)
  - _self_

agent:
  action_mask: true

hydra:
  sweeper:
    params:
      noise: default
      arm: belief_route
      env.observe_map: true,false
      seed: 0,1,2,3,4
