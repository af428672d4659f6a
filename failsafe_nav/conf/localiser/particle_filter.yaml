# FastSLAM (Rao-Blackwellized particle filter). Defaults to the FastSLAM 2.0 proposal with 1.25x the
# odometry noise, chosen by measurement (docs/estimators.md); the paper's FastSLAM 1.0 is
# localiser=particle_filter_paper (or localiser.proposal=fastslam1 localiser.motion_noise_scale=1).
defaults:
  - /schema/localiser/particle_filter@_here_
  - _self_
