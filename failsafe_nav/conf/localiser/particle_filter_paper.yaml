# The paper's localiser as it describes it (section 3.2): FastSLAM 1.0 assuming the simulator's
# odometry noise. The paper's ablation experiments use it; particle_filter defaults to FastSLAM 2.0.
defaults:
  - particle_filter
  - _self_

proposal: fastslam1
motion_noise_scale: 1.0
