defaults:
  - /schema/localiser/dead_reckoning@_here_
  - _self_

_target_: failsafe_nav.localisation.DeadReckoningLocaliser
dt: ${env.dt}
v_std: ${env.motion_noise.v_std}
w_std: ${env.motion_noise.w_std}
