# @package _global_
# Safety levers other than the action mask (issue 40's second item), each alone on the main job
# without the mask (EKF-SLAM on map=route_mix, arm=belief_route, 400k frames), 3 seeds, on the route
# study's held-out episodes: the collision's cost x3 (lever=collision_x3), a clearance term from the
# nearest reading (lever=clearance), one-step TD targets (lever=one_step), plain DQN targets instead of
# double DQN's (lever=single_dqn):
#   python -m failsafe_nav.train -m +experiment=safety_levers hydra/launcher=joblib \
#     hydra.sweep.dir=multirun/safety_levers
# The unmasked baseline is the route study's belief_route arm (docs/learnable_gap.md); the mask's
# arm is +experiment=map_observation_study env.observe_map=false.
# Rerunning with the same hydra.sweep.dir continues it (finished jobs are skipped, interrupted ones resume).
defaults:
  - route_study
  - override /arm: belief_route  # the study's job as a single run too (the sweeper's arm is for its dir names)
  - _self_

hydra:
  sweeper:
    params:
      noise: default
      arm: belief_route
      lever: collision_x3,clearance,one_step,single_dqn
      seed: 0,1,2
