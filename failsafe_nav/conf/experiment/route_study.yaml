# @package _global_
# Paths the localiser can follow (issue 16): every arm trains on the route-choice mix (map=route_mix:
# the four default generators plus strait and inlet) under EKF-SLAM, 400k frames, and is evaluated
# on 200 held-out episodes of the default maps, of each new family (islands: held out of training),
# and of the crossing and bay example maps, plus under the true pose (the ceiling, eval_under/ground_truth).
#   python -m failsafe_nav.train -m +experiment=route_study hydra/launcher=joblib hydra.sweep.dir=multirun/route_study
# The oracle planners' rows, on the same episodes (no training, no seeds):
#   python -m failsafe_nav.evaluate -m +experiment=route_study agent=coastal_planner,shortest_planner \
#     arm=belief_stop noise=default,x3 seed=0 hydra.sweep.dir=multirun/route_study_planners
# Rerunning with the same hydra.sweep.dir continues it (finished jobs are skipped, interrupted ones resume).
defaults:
  - /map@eval.maps.default_maps: mixed
  - /map@eval.maps.strait: strait
  - /map@eval.maps.inlet: inlet
  - /map@eval.maps.islands_heldout: islands
  - /map@eval.maps.crossing: file
  - /map@eval.maps.bay: file
  - /localiser@eval.under.ground_truth: ground_truth
  - override /map: route_mix
  - override /localiser: ekf_slam

eval:
  episodes: 200
  trace_episodes: 2
  maps:
    crossing:
      path: crossing
    bay:
      path: bay

recorder:
  episodes: 2

train:
  total_frames: 400000
  validation_every_frames: 100000
  checkpoint_every_frames: 100000
  progress_bar: false

hydra:
  sweeper:
    params:
      noise: default,x3
      arm: baseline,belief_stop,belief_route
      seed: 0,1,2,3,4
