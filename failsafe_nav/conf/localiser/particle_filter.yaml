# FastSLAM (Rao-Blackwellized particle filter). Defaults to the FastSLAM 2.0 proposal with 1.25x the
# odometry noise, chosen by measurement (docs/estimators.md); the paper's FastSLAM 1.0 is
# localiser=particle_filter_paper (or localiser.proposal=fastslam1 localiser.motion_noise_scale=1).
defaults:
  - /schema/localiser/particle_filter@_here_
  - _self_

_target_: failsafe_nav.localisation.ParticleFilterLocaliser
dt: ${env.dt}
v_std: ${env.motion_noise.v_std}
w_std: ${env.motion_noise.w_std}
range_std: ${env.sensor_noise.range_std}
bearing_std: ${env.sensor_noise.bearing_std}
seed: ${seed}
sensor_range: ${env.sensor_range}
