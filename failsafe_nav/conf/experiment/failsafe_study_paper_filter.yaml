# @package _global_
# The failsafe study's second part, under the paper's particle filter (FastSLAM 1.0, P = 100):
# odometry noise {default, 7x} x arm {baseline, failsafe} x 5 seeds = 20 jobs.
#   python -m failsafe_nav.train -m +experiment=failsafe_study_paper_filter hydra/launcher=joblib hydra.sweep.dir=multirun/failsafe_study_paper_filter
defaults:
  - failsafe_study
  - override /localiser: particle_filter_paper

hydra:
  sweeper:
    params:
      noise: default,x7
      arm: baseline,failsafe
      seed: 0,1,2,3,4
