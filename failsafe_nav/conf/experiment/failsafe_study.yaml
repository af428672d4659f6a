# @package _global_
# When does a fail-safe help? Under EKF-SLAM (the estimator docs/estimators.md recommends):
# odometry noise {default, 3x, 7x} x arm {baseline, failsafe (the paper's r_lost), belief (lost =
# the belief too wide, a goal confidence, the belief's spread observed)} x 5 seeds = 45 jobs.
# Every job is evaluated on the default maps and on two maps where the straight line crosses open
# space (eval_under/map_crossing/, eval_under/map_bay/).
#   python -m failsafe_nav.train -m +experiment=failsafe_study hydra/launcher=joblib hydra.sweep.dir=multirun/failsafe_study
# Rerunning with the same hydra.sweep.dir continues it (finished jobs are skipped, interrupted ones resume).
# The paper's-filter part: +experiment=failsafe_study_paper_filter.
defaults:
  - /map@eval.maps.crossing: file
  - /map@eval.maps.bay: file
  - override /localiser: ekf_slam

eval:
  episodes: 200
  trace_episodes: 2
  maps:
    crossing:
      path: crossing  # a shipped example map (failsafe_nav/maps/crossing.yaml)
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
      noise: default,x7,x3
      arm: baseline,failsafe,belief
      seed: 0,1,2,3,4
